"""`imlectl train`: assemble data, model and objective, then run the loop with checkpoints."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from torch import nn

from imlectl.artifacts import claim_output, input_record, read_manifest
from imlectl.artifacts.manifest import MANIFEST_NAME
from imlectl.config import RunConfig, TrainConfig
from imlectl.datasets.eth_ucy.prepare import NAV_WINDOWS_KIND
from imlectl.datasets.windows import RETURN_DISCOUNT, load_windows
from imlectl.errors import ArtifactError, ConfigError, ImlectlError
from imlectl.families import Family, family_spec, selection_boundary
from imlectl.models.checkpoint import (
    CHECKPOINT_KIND,
    CheckpointInfo,
    TrainingState,
    check_weights,
    load_training_state,
    read_checkpoint_info,
    save_checkpoint,
)
from imlectl.models.frozen import require_cpp_compiler
from imlectl.models.registry import build_model
from imlectl.models.unet import TemporalUNet, set_layout
from imlectl.training.data import WindowTensors
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.families import build_objective
from imlectl.training.loop import LoopCallbacks, run_loop
from imlectl.training.nav_data import NAV_ENV, NavWindowTensors, load_nav_tensors


def train_model(
    data: Path,
    out: Path,
    config: RunConfig,
    *,
    seed: int,
    family: str = "imle",
    resume: bool = False,
    weights: Path | None = None,
    progress: Callable[[int], None] | None = None,
    on_start: Callable[[int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    shard: Shard = SINGLE_PROCESS,
) -> CheckpointInfo:
    """Train (or continue training) a model of `family` on a windows artifact; returns the final checkpoint info.

    The data artifact's kind picks the path: `windows` (D4RL format) or `eth-ucy-windows` (navigation,
    imlectl/training/nav_data.py; the families whose spec says `navigation`, imlectl/families.py). The family's
    rules (`Family.validate`) are checked first, before `out` is touched.

    `on_start(first_step)` is called once the data is loaded, before the first step. When `stop_requested()`
    turns true, training saves a checkpoint at the next step where a resumed run continues exactly (a cIMLE
    selection boundary) and returns; the returned info's step is then below `train.steps`. The run holds `out`'s
    writer lock throughout (a second `train` on it refuses), and first restores a run killed between its two
    renames.

    Under data parallelism (`shard`, imlectl/training/distributed.py) every rank calls this with the same
    arguments; rank 0 holds the lock and writes, the others read the run it restored and compute their share.
    """
    family_spec(family).validate(config)
    with _claim_on_main_rank(out, CHECKPOINT_KIND, [data] + ([weights] if weights else []), shard):
        return _train(data, Path(out), config, seed, family, resume, weights, progress, on_start, stop_requested, shard)


@contextlib.contextmanager
def _claim_on_main_rank(out: Path, kind: str, inputs: list[Path], shard: Shard) -> Iterator[None]:
    """`claim_output` on the main rank; every rank waits for it, and all fail together if it fails."""
    with contextlib.ExitStack() as stack:
        failure: ImlectlError | None = None
        if shard.is_main:
            try:
                stack.enter_context(claim_output(out, kind, inputs))
            except ImlectlError as error:
                failure = error
        if shard.any(failure is not None):
            raise failure or ArtifactError(f"{out}: rank 0 could not take the run folder")
        yield


def _train(
    data: Path,
    out: Path,
    config: RunConfig,
    seed: int,
    family: str,
    resume: bool,
    weights: Path | None,
    progress: Callable[[int], None] | None,
    on_start: Callable[[int], None] | None,
    stop_requested: Callable[[], bool] | None,
    shard: Shard,
) -> CheckpointInfo:
    """`train_model`'s work, while it (or its main rank) owns `out`."""
    spec = family_spec(family)
    tensors, facts = training_data(data, config, family, weights)
    data_record = input_record(data)
    info = CheckpointInfo(run=config, family=family, **facts, step=0, seed=seed, data_sha256=data_record["sha256"])
    state = _resume_state(out, info) if resume else _refuse_existing(out)
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    model = build_model(info)
    if state:
        check_weights(model, state.model, out / "model.safetensors")
        check_weights(model, state.ema, out / "ema.safetensors")
    configure_network(model, config.train)
    _check_split(config, spec, shard)
    objective = build_objective(family, model, tensors, config, shard)
    inputs = [data_record] + ([input_record(weights)] if weights else [])

    def save(snapshot: TrainingState) -> None:
        if shard.is_main:
            save_checkpoint(out, replace(info, step=snapshot.step), snapshot, inputs)

    if on_start:
        on_start(state.step if state else 0)
    boundary = spec.resumable_step_multiple(config)
    callbacks = LoopCallbacks(save, progress, stop_requested, boundary)
    final = run_loop(model, objective, config.train, generator, callbacks, state, shard)
    return replace(info, step=final.step)


def _check_split(config: RunConfig, spec: Family, shard: Shard) -> None:
    """Refuse the sizes the family splits over the ranks (mini-batches, cIMLE selection sets) where uneven."""
    for key in spec.split_keys:
        section, _, name = key.partition(".")
        size = getattr(getattr(config, section), name)
        if size % shard.world_size:
            raise ConfigError(f"{key} = {size} does not split evenly over {shard.world_size} processes")


def resumable_step_multiple(config: RunConfig) -> int:
    """The smallest number of optimizer steps that ends on a cIMLE selection boundary (mini-batches a multiple
    of `imle.inner_steps`), where a checkpoint resumes exactly (the imle family's `resume_every`)."""
    return selection_boundary(config)


def configure_network(model: nn.Module, config: TrainConfig) -> None:
    """Set the U-Net's memory layout and compile it in place, as `train.layout` / `train.compile` ask.

    `nn.Module.compile` keeps the parameter names, so checkpoints are the same as an uncompiled run's.
    """
    set_layout(model, config.layout)
    if not config.compile:
        return
    require_cpp_compiler("train.compile")
    for module in model.modules():
        if isinstance(module, TemporalUNet):
            module.compile(dynamic=False)  # one graph per shape: selection and step batches


def training_data(
    data: Path, config: RunConfig, family: str, weights: Path | None = None
) -> tuple[WindowTensors | NavWindowTensors, dict[str, Any]]:
    """Resident tensors of a windows artifact and the checkpoint facts it implies, by the artifact's kind."""
    if read_manifest(data).kind == NAV_WINDOWS_KIND:
        return _navigation_data(data, config, family, weights)
    return _d4rl_data(data, config, family, weights)


def _d4rl_data(
    data: Path, config: RunConfig, family: str, weights: Path | None
) -> tuple[WindowTensors, dict[str, Any]]:
    """Tensors and checkpoint facts of a D4RL-format `windows` artifact."""
    windows = load_windows(data, weights)
    returns = family_spec(family).returns
    if returns and windows.conditioning != "start":
        raise ConfigError(f"{data}: `model` {family} trains on locomotion windows (hopper, ...), not {windows.env}")
    if returns and config.value.discount != RETURN_DISCOUNT:
        raise ConfigError(f"value.discount: the windows' returns are discounted by {RETURN_DISCOUNT}")
    if windows.horizon != config.task.horizon:
        raise ConfigError(
            f"{data}: windows have horizon {windows.horizon}, preset {config.task.name} needs {config.task.horizon}; "
            f"re-run `imlectl data prepare` with `horizon` {config.task.horizon}"
        )
    task_env = f"{config.task.name}-v1"
    if windows.env.startswith("maze2d") and windows.env != task_env:
        raise ConfigError(f"{data}: data is {windows.env}, preset {config.task.name} is for {task_env}")
    facts = {
        "env": windows.env,
        "observation_dim": windows.observation_dim,
        "transition_dim": windows.transition_dim,
        "condition_dim": windows.condition_dim,
        "normalizer": windows.normalizer,
    }
    return WindowTensors.from_windows(windows), facts


def _navigation_data(
    data: Path, config: RunConfig, family: str, weights: Path | None
) -> tuple[NavWindowTensors, dict[str, Any]]:
    """Tensors and checkpoint facts of an `eth-ucy-windows` artifact (imlectl/training/nav_data.py)."""
    family_spec(family).check_navigation(config, str(data))
    tensors = load_nav_tensors(data, config.task.horizon, weights)
    facts = {
        "env": NAV_ENV,
        "observation_dim": tensors.observation_dim,
        "transition_dim": 2,
        "condition_dim": tensors.layout.condition_dim,
        "normalizer": tensors.normalizer,
        "navigation": tensors.checkpoint_facts(),
    }
    return tensors, facts


def _refuse_existing(out: Path) -> None:
    if (Path(out) / MANIFEST_NAME).exists():
        raise ArtifactError(f"{out}: already holds a run; pass `resume` to continue it or choose another `out`")
    return None


def _resume_state(out: Path, info: CheckpointInfo) -> TrainingState | None:
    """The saved state, after checking that the run matches the data and architecture asked for."""
    if not (Path(out) / MANIFEST_NAME).exists():
        return None  # nothing saved yet: --resume starts from scratch
    saved = read_checkpoint_info(out)
    if saved.data_sha256 != info.data_sha256:
        raise ConfigError(f"{out}: was trained on other data (sha256 {saved.data_sha256[:12]}...); cannot resume")
    if saved.family != info.family:
        raise ConfigError(f"{out}: holds a {saved.family} run, not {info.family}; cannot resume")
    for part in ("task", "model", "imle", "diffusion", "flow", "value"):
        if getattr(saved.run, part) != getattr(info.run, part):
            raise ConfigError(f"{out}: saved {part} config differs from the one asked for; cannot resume")
    if saved.seed != info.seed:
        raise ConfigError(f"{out}: was started with `seed` {saved.seed}, not {info.seed}")
    state = load_training_state(out)
    if state.step >= info.run.train.steps:
        raise ConfigError(f"{out}: already at step {state.step}; pass a larger `steps` to train further")
    return state
