"""`imlectl diagnose`: what an IMLE generator makes of the conditions of its data's windows, a row per window.

For a seeded sample of windows (D4RL `windows`: episode-start windows and the others, up to `--windows` of
each; `eth-ucy-windows`: the held-out test split), K candidates are generated from each window's condition,
in the normalised space the model was trained in, and compared with the window:

- `first_action_std`: the candidates' spread, the std over K of the first action (mean over its dimensions);
  `first_step_std` the same for the first planned step, the observation at step 1 (the first waypoint a Maze2D
  plan is tracked to; the predicted next state in locomotion). Navigation trajectories are controls: n/a.
- `first_action_error`: the mean over K of the squared L2 distance of a candidate's first action to the window's.
- `min_of_k_mse`: the smallest over K of a candidate's mean squared error over the whole window (the cIMLE
  objective's nearest sample, per element). A D4RL windows artifact has no held-out split: on the run's own
  data these are training windows (coverage); pass windows of other data of the same env (e.g. another seed of
  `data generate maze2d`) for held-out ones. Navigation's are the test split (held out).
- Maze2D: `plan_max_step` / `data_max_step`, the largest per-step displacement (grid units) of any candidate
  and of the window itself: a plan that moves faster than the data's ball cannot be tracked.
- Navigation: `path_spread_mid_m` / `path_spread_end_m`, the candidates' spread in metres, the norm of the
  per-axis std over K of the planned position p_t = p_0 + dt sum u at mid-horizon and at the last step. A plan
  detours round a pedestrian by about a metre; candidates that spread a few centimetres give the selection
  nothing to choose from.
- With `--weights` (D4RL): each window's loss weight, and the mean weight of all windows by their first step
  in the episode (`weight_by_episode_offset`).

The artifact (kind `diagnostics`): `windows.parquet` (one row per window), `diagnostics.png`, `manifest.json`
(config and the summary rows `imlectl diagnose` prints; a quantity that does not apply to the domain has
value None and says why).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from imlectl.artifacts import Manifest, atomic_directory, input_record, read_manifest, write_manifest, write_table
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.control.weights_artifact import (
    WEIGHTS_KIND,
    WindowReturns,
    read_window_returns,
    weight_by_episode_offset,
)
from imlectl.datasets.eth_ucy.prepare import NAV_WINDOWS_KIND
from imlectl.datasets.eth_ucy.windows import read_nav_windows
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.datasets.windows import WINDOWS_KIND, window_conditioning
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.imle import IMLEGenerator
from imlectl.models.nav_condition import nav_condition
from imlectl.models.registry import load_model
from imlectl.planners.imle_nav import navigation_facts
from imlectl.training.data import WindowTensors
from imlectl.training.run import training_data

DIAGNOSTICS_KIND: Final[str] = "diagnostics"
DIAGNOSTICS_SCHEMA_VERSION: Final[int] = 1
register_kind(
    ArtifactKind(
        DIAGNOSTICS_KIND,
        DIAGNOSTICS_SCHEMA_VERSION,
        "`diagnose`: per-window generator diagnostics and their plot",
    )
)
TABLE_FILE: Final[str] = "windows.parquet"
PLOT_FILE: Final[str] = "diagnostics.png"
EPISODE_START: Final[str] = "episode-start"  # window groups: a D4RL window at step 0 of its episode,
OTHER: Final[str] = "other"  # any later D4RL window,
TEST: Final[str] = "test"  # a navigation test-split window
CHUNK: Final[int] = 32  # windows per forward pass
POSITION_COLUMNS: Final = slice(0, 2)  # Maze2D rows start with qpos (row, col)


@dataclass(frozen=True)
class Probe:
    """The windows to diagnose, normalised as the checkpoint's data, with what is known about each."""

    window_ids: np.ndarray  # (N,) window_id in the windows artifact
    groups: np.ndarray  # (N,) EPISODE_START, OTHER or TEST
    trajectories: torch.Tensor  # (N, H, D) normalised
    conditions: torch.Tensor  # (N, C) normalised
    episode_steps: np.ndarray | None  # (N,) the window's first step in its episode (D4RL), else None
    weights: np.ndarray | None  # (N,) loss weights (with --weights), else None
    reference: str  # what the windows are to the model (held out or trained on)


def checkpoint_domain(info: CheckpointInfo) -> str:
    """navigation (eth-ucy-windows), locomotion (start-conditioned D4RL windows) or maze2d."""
    if info.navigation is not None:
        return "navigation"
    return "locomotion" if window_conditioning(info.env) == "start" else "maze2d"


def candidate_metrics(candidates: np.ndarray, targets: np.ndarray, action_start: int, step_stop: int | None) -> dict:
    """Per-window metrics of normalised candidates (N, K, H, D) against their windows (N, H, D).

    The action is columns action_start: of a row; the first planned step is columns :step_stop of row 1 (None:
    the trajectory has no observations). Returns arrays (N,) (`first_step_std` None without observations).
    """
    first = candidates[:, :, 0, action_start:]
    error = np.square(first - targets[:, None, 0, action_start:]).sum(-1)
    whole = np.square(candidates - targets[:, None]).mean(axis=(2, 3))
    return {
        "first_action_std": first.std(axis=1).mean(-1),
        "first_step_std": None if step_stop is None else candidates[:, :, 1, :step_stop].std(axis=1).mean(-1),
        "first_action_error": error.mean(1),
        "min_of_k_mse": whole.min(1),
    }


def path_spread(controls: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The candidates' position spread (m) at mid-horizon and at the last step, of controls (N, K, H, 2) in m/s:
    the norm of the per-axis std over K of p_t - p_0 = dt sum_{s<t} u_s. Returns two arrays (N,)."""
    positions = dt_s * np.cumsum(controls, axis=2)
    spread = np.linalg.norm(positions.std(axis=1), axis=-1)  # (N, H)
    return spread[:, controls.shape[2] // 2 - 1], spread[:, -1]


def largest_step(positions: np.ndarray) -> np.ndarray:
    """The largest displacement between consecutive steps of positions (..., H, 2): shape (...)."""
    return np.linalg.norm(np.diff(positions, axis=-2), axis=-1).max(-1)


@dataclass(frozen=True)
class Diagnosis:
    """A diagnosis ready to run: the model, the chosen windows and the settings (`prepare_diagnosis`)."""

    model: IMLEGenerator
    info: CheckpointInfo
    domain: str  # checkpoint_domain
    probe: Probe
    num_candidates: int  # K
    seed: int
    config: dict[str, Any]  # the artifact's config, less the summary
    inputs: list[dict[str, str]]  # the artifact's input records
    weight_curve: tuple[np.ndarray, np.ndarray] | None  # (every window's first step in its episode, its weight)


def prepare_diagnosis(
    checkpoint: Path,
    data: Path,
    *,
    weights: Path | None = None,
    seed: int = 0,
    windows: int = 256,
    candidates: int | None = None,
) -> Diagnosis:
    """Check the inputs, load the model and choose the windows; ConfigError for a checkpoint that is not an IMLE
    run, data its model does not fit (another kind, env, horizon or dimensions), or weights of other windows.

    `data` may be other windows than the run's (e.g. made from `data generate maze2d --seed 1`): they are then
    normalised as the run's data, and the reference says so.
    """
    if windows <= 0:
        raise ConfigError(f"`windows` must be > 0, got {windows}")
    if candidates is not None and candidates <= 0:
        raise ConfigError(f"`num_candidates` must be > 0, got {candidates}")
    model, info = load_model(checkpoint)
    if not isinstance(model, IMLEGenerator):
        raise ConfigError(f"{checkpoint}: a {info.family} run; `imlectl diagnose` reads IMLE runs (imle family)")
    domain = checkpoint_domain(info)
    read_manifest(data, NAV_WINDOWS_KIND if domain == "navigation" else WINDOWS_KIND)
    data_record = input_record(data)
    trained_on = data_record["sha256"] == info.data_sha256
    if weights is not None and domain == "navigation":
        raise ConfigError("`weights`: navigation windows have no episode steps to weigh by; leave it out")
    inputs = [input_record(checkpoint), data_record]
    if weights is not None:
        inputs.append(_check_weights(weights, data, data_record["sha256"]))
    rng = np.random.default_rng(seed)
    by_step, weight_curve = None, None
    if domain == "navigation":
        probe = _navigation_probe(data, info, windows, rng, trained_on)
    else:
        tensors, facts = training_data(data, info.run, info.family, weights)
        found = (facts["env"].split("-")[0], facts["observation_dim"], facts["transition_dim"], facts["condition_dim"])
        wanted = (info.env.split("-")[0], info.observation_dim, info.transition_dim, info.condition_dim)
        if found != wanted:
            raise ConfigError(
                f"{data}: {facts['env']} windows (observation, transition, condition dims {found[1:]}) do not fit "
                f"{checkpoint}, trained on {info.env} {wanted[1:]}"
            )
        source = read_window_returns(data)
        probe = _d4rl_probe(source, tensors, facts["normalizer"], info, windows, rng, trained_on)
        if tensors.weights is not None:
            weight_curve = (source.episode_offsets, tensors.weights[torch.from_numpy(source.ids)].numpy())
            by_step = weight_by_episode_offset(weight_curve[1], weight_curve[0])
    k = candidates or info.run.plan.num_candidates
    config = {
        "checkpoint": str(checkpoint),
        "checkpoint_step": info.step,
        "data": str(data),
        "weights": None if weights is None else str(weights),
        "env": info.env,
        "domain": domain,
        "seed": seed,
        "windows": windows,
        "num_candidates": k,
        "reference": probe.reference,
        "weight_by_episode_step": by_step,
    }
    return Diagnosis(model, info, domain, probe, k, seed, config, inputs, weight_curve)


def run_diagnosis(
    diagnosis: Diagnosis, out: Path | None = None, progress: Callable[[int], None] | None = None
) -> dict[str, Any]:
    """Generate and measure; write the artifact to `out` (when given). Returns {"config" (with the summary),
    "summary", "table"} (table: column -> values, one row per window)."""
    probe, count = diagnosis.probe, len(diagnosis.probe.window_ids)
    generator = torch.Generator().manual_seed(diagnosis.seed)
    columns = _generate_columns(diagnosis, generator, progress)
    table = {
        "window_id": probe.window_ids.tolist(),
        "group": probe.groups.tolist(),
        "episode_step": _optional(probe.episode_steps, count),
        "weight": _optional(probe.weights, count),
        **{name: _optional(values, count) for name, values in columns.items()},
    }
    summary = summarize(table, diagnosis.domain, diagnosis.config["weight_by_episode_step"], probe.reference)
    config = diagnosis.config | {"summary": summary}
    if out is not None:
        _write(Path(out), table, config, diagnosis.inputs, diagnosis.weight_curve)
    return {"config": config, "summary": summary, "table": table}


def _check_weights(weights: Path, data: Path, data_sha256: str) -> dict[str, str]:
    """The input record of a weights artifact made from `data` (whose manifest hashes to data_sha256)."""
    manifest = read_manifest(weights, WEIGHTS_KIND)
    if not any(record["sha256"] == data_sha256 for record in manifest.inputs):
        raise ConfigError(f"{weights}: weights of other windows than {data}")
    return input_record(weights)


def _d4rl_probe(
    source: WindowReturns,
    tensors: WindowTensors,
    data_normalizer: LimitsNormalizer,
    info: CheckpointInfo,
    windows: int,
    rng: np.random.Generator,
    trained_on: bool,
) -> Probe:
    """Up to `windows` episode-start windows and as many others, drawn without replacement, moved from the data's
    normalised space (`data_normalizer`) into the checkpoint's (the identity when the data is the run's own)."""
    offsets = source.episode_offsets
    picked = [
        np.sort(rng.choice(pool, size=min(windows, len(pool)), replace=False))
        for pool in (np.flatnonzero(offsets == 0), np.flatnonzero(offsets > 0))
    ]
    rows = np.concatenate(picked)
    ids = source.ids[rows]
    trajectories, conditions, weights = tensors.batch(torch.from_numpy(ids))
    obs = info.observation_dim
    trajectories = info.normalizer.normalize(data_normalizer.unnormalize(trajectories.numpy()))
    observations = conditions.numpy().reshape(len(ids), -1, obs)  # the start (and the goal) observation
    observations = info.normalizer.sliced(0, obs).normalize(data_normalizer.sliced(0, obs).unnormalize(observations))
    return Probe(
        window_ids=ids,
        groups=np.array([EPISODE_START] * len(picked[0]) + [OTHER] * len(picked[1])),
        trajectories=torch.from_numpy(trajectories),
        conditions=torch.from_numpy(observations.reshape(len(ids), -1)),
        episode_steps=offsets[rows],
        weights=None if tensors.weights is None else weights.numpy(),
        reference="the run's training windows (a windows artifact has no held-out split)"
        if trained_on
        else "other windows than the run's (held out if made from other raw data)",
    )


def _navigation_probe(
    data: Path, info: CheckpointInfo, windows: int, rng: np.random.Generator, trained_on: bool
) -> Probe:
    """Up to `windows` test-split windows, conditioned and normalised as the checkpoint's planner does."""
    arrays, index, config = read_nav_windows(data, "test")
    layout, condition_normalizer = navigation_facts(info)
    if int(config["horizon"]) != layout.horizon or abs(float(config["dt_s"]) - layout.dt_s) > 1e-9:
        raise ConfigError(
            f"{data}: windows of H {config['horizon']} at dt {config['dt_s']:g} s; the checkpoint was trained for "
            f"H {layout.horizon} at dt {layout.dt_s:g} s"
        )
    rows = np.sort(rng.choice(len(index), size=min(windows, len(index)), replace=False))
    cond = nav_condition(
        layout,
        arrays["ego/state"][rows],
        arrays["ego/goal"][rows],
        arrays["neighbours/history"][rows][:, :, -1],
        arrays["neighbours/mask"][rows].astype(bool),
        arrays["ego/history"][rows],
    )
    controls = arrays["ego/controls"][rows].astype(np.float32)
    return Probe(
        window_ids=index.window_id.to_numpy()[rows],
        groups=np.array([TEST] * len(rows)),
        trajectories=torch.from_numpy(info.normalizer.normalize(controls)),
        conditions=torch.from_numpy(condition_normalizer.normalize(cond)),
        episode_steps=None,
        weights=None,
        reference=(
            "held-out windows (the test split)" if trained_on else "the test split of other windows than the run's"
        ),
    )


@torch.inference_mode()
def _generate_columns(
    diagnosis: Diagnosis, generator: torch.Generator, progress: Callable[[int], None] | None
) -> dict[str, np.ndarray | None]:
    """The per-window metric columns, K candidates per window, CHUNK windows per forward pass."""
    model, info, probe, domain = diagnosis.model, diagnosis.info, diagnosis.probe, diagnosis.domain
    navigation = domain == "navigation"
    action_start = 0 if navigation else info.observation_dim
    step_stop = None if navigation else info.observation_dim
    dt_s = navigation_facts(info)[0].dt_s if navigation else 0.0
    parts: dict[str, list[np.ndarray]] = {}
    for begin in range(0, len(probe.window_ids), CHUNK):
        cond = probe.conditions[begin : begin + CHUNK]
        targets = probe.trajectories[begin : begin + CHUNK].numpy()
        generated = model.generate(cond, diagnosis.num_candidates, generator).float().numpy()
        metrics = candidate_metrics(generated, targets, action_start, step_stop)
        if navigation:
            metrics["path_spread_mid_m"], metrics["path_spread_end_m"] = path_spread(
                info.normalizer.unnormalize(generated), dt_s
            )
        if domain == "maze2d":
            raw_plans = info.normalizer.unnormalize(generated)[..., POSITION_COLUMNS]
            raw_windows = info.normalizer.unnormalize(targets)[..., POSITION_COLUMNS]
            metrics["plan_max_step"] = largest_step(raw_plans).max(axis=1)
            metrics["data_max_step"] = largest_step(raw_windows)
        for name, values in metrics.items():
            if values is not None:
                parts.setdefault(name, []).append(values)
        if progress:
            progress(len(cond))
    names = ("first_action_std", "first_step_std", "first_action_error", "min_of_k_mse")
    names += ("plan_max_step", "data_max_step", "path_spread_mid_m", "path_spread_end_m")
    return {name: np.concatenate(parts[name]) if name in parts else None for name in names}


def _optional(values: np.ndarray | None, count: int) -> list:
    """A column's values as a list, or `count` nulls where the quantity does not apply."""
    return [None] * count if values is None else np.asarray(values).tolist()


def summarize(
    table: dict[str, list], domain: str, weight_by_step: dict[str, float] | None, reference: str
) -> list[dict[str, Any]]:
    """The summary rows: {quantity, windows, value (None: n/a), note} for each diagnostic."""
    groups = np.asarray(table["group"])

    def mean(column: str, keep: np.ndarray | None = None) -> dict[str, Any]:
        values = np.asarray(table[column], dtype=object)
        chosen = values if keep is None else values[keep]
        if chosen.size == 0 or chosen[0] is None:
            return {"windows": int(chosen.size), "value": None}
        return {"windows": int(chosen.size), "value": float(np.mean(chosen.astype(np.float64)))}

    def row(quantity: str, stats: dict[str, Any], note: str) -> dict[str, Any]:
        return {"quantity": quantity, **stats, "note": note}

    na = {"windows": 0, "value": None}
    navigation = domain == "navigation"
    rows = [
        row("first-action std over K", mean("first_action_std"), "mean over windows; normalised units"),
        row(
            "first-planned-step std over K",
            na if navigation else mean("first_step_std"),
            "n/a: navigation plans are controls" if navigation else "the observation at step 1",
        ),
        row("min-of-K MSE to the windows", mean("min_of_k_mse"), reference),
    ]
    if navigation:
        for column, where in (("path_spread_mid_m", "mid-horizon"), ("path_spread_end_m", "last step")):
            rows.append(row(f"path spread over K, {where}", mean(column), "metres; mean over windows"))
        rows.append(row("first-action error (squared L2)", mean("first_action_error"), "test windows"))
        rows.append(row("first-action error, episode-start windows", na, "n/a: navigation windows have no episodes"))
    else:
        rows.append(row("path spread over K", na, "n/a: a navigation diagnostic"))
        for group, name in ((EPISODE_START, "episode-start windows"), (OTHER, "later windows")):
            stats = mean("first_action_error", groups == group)
            note = "step 0 of an episode" if group == EPISODE_START else "step > 0 of an episode"
            rows.append(row(f"first-action error, {name}", stats, note if stats["windows"] else "n/a: none"))
    if weight_by_step is None:
        reason = "n/a: navigation windows have no episodes" if navigation else "n/a: no --weights"
        rows.append(row("mean weight by episode step", na, reason))
    else:
        for steps, value in weight_by_step.items():
            rows.append(row(f"mean weight, episode step {steps}", {"windows": None, "value": value}, "all windows"))
    if domain == "maze2d":
        for column, name in (("plan_max_step", "plans"), ("data_max_step", "data windows")):
            values = np.asarray(table[column], dtype=np.float64)
            stats = {"windows": len(values), "value": float(values.max())}
            rows.append(row(f"largest per-step displacement, {name}", stats, "grid units; max over windows"))
    else:
        rows.append(row("largest per-step displacement", na, "n/a: a Maze2D diagnostic"))
    return rows


def _write(
    out: Path,
    table: dict[str, list],
    config: dict[str, Any],
    inputs: list[dict[str, str]],
    weight_curve: tuple[np.ndarray, np.ndarray] | None,
) -> None:
    """The artifact, atomically: the table, the plot and the manifest. `weight_curve`: (every window's first
    step in its episode, its weight), for the plot's weight-by-step panel."""
    from imlectl.diagnostics.plot import plot_diagnostics

    with atomic_directory(out, DIAGNOSTICS_KIND, [Path(record["path"]) for record in inputs]) as tmp:
        write_table(tmp / TABLE_FILE, table)
        plot_diagnostics(tmp / PLOT_FILE, table, config, weight_curve)
        manifest = Manifest(DIAGNOSTICS_KIND, DIAGNOSTICS_SCHEMA_VERSION, "diagnose", config, inputs)
        write_manifest(tmp, manifest)
