"""Checkpoints: a `checkpoint` artifact folder of safetensors weights and JSON, rewritten atomically.

Files: `model.safetensors` (training weights), `ema.safetensors` (EMA weights, used for planning),
`optimizer.safetensors` (Adam moments and the RNG state), `state.json` (step and optimizer hyperparameters),
`train_log.parquet`. The manifest's config holds the resolved RunConfig and the data facts a planner needs
(dimensions, normaliser). Nothing is ever unpickled.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from imlectl.artifacts import Manifest, atomic_directory, read_manifest, read_table, write_manifest, write_table
from imlectl.artifacts.manifest import check_schema
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.config import RunConfig
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ArtifactError
from imlectl.models.nav_condition import NavLayout

CHECKPOINT_KIND = "checkpoint"
CHECKPOINT_SCHEMA_VERSION = 1
register_kind(
    ArtifactKind(
        CHECKPOINT_KIND,
        CHECKPOINT_SCHEMA_VERSION,
        "a training run: weights, optimizer state, training log",
    )
)
OBJECTIVE_STATE_FILE = "objective.safetensors"  # present when the objective keeps state of its own


@dataclass
class TrainingState:
    """Everything needed to continue a run exactly."""

    step: int
    model: dict[str, torch.Tensor]
    ema: dict[str, torch.Tensor]
    optimizer: dict[str, Any]
    rng: torch.Tensor
    log: list[dict[str, float]]
    objective: dict[str, torch.Tensor] = field(default_factory=dict)  # an objective's own state (adaptive IMLE)


@dataclass(frozen=True)
class NavigationFacts:
    """What a navigation checkpoint records for its planners: the condition layout (imlectl/models/nav_condition.py),
    the condition normaliser, and what its trajectories are."""

    layout: NavLayout
    condition_normalizer: LimitsNormalizer
    trajectory: str = "ego-centric (translated, not rotated) single-integrator controls u_0..u_{H-1}"

    def as_dict(self) -> dict[str, Any]:
        norm = self.condition_normalizer
        return {
            "layout": self.layout.as_dict(),
            "condition_normalizer": {"low": norm.low.tolist(), "high": norm.high.tolist()},
            "trajectory": self.trajectory,
        }

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> NavigationFacts:
        norm = record["condition_normalizer"]
        low, high = np.asarray(norm["low"], np.float32), np.asarray(norm["high"], np.float32)
        return cls(NavLayout.from_dict(record["layout"]), LimitsNormalizer(low, high), record["trajectory"])


@dataclass(frozen=True)
class CheckpointInfo:
    """What a checkpoint says about itself (its manifest config)."""

    run: RunConfig
    family: str  # "imle"
    env: str  # dataset env, e.g. "maze2d-umaze-v1"
    observation_dim: int
    transition_dim: int
    condition_dim: int
    normalizer: LimitsNormalizer
    step: int
    seed: int
    data_sha256: str
    # Navigation runs only (eth-ucy-windows data); None for other data
    navigation: NavigationFacts | None = None

    def as_dict(self) -> dict[str, Any]:
        extra = {} if self.navigation is None else {"navigation": self.navigation.as_dict()}
        return {
            "run": self.run.as_dict(),
            "family": self.family,
            "env": self.env,
            "observation_dim": self.observation_dim,
            "transition_dim": self.transition_dim,
            "condition_dim": self.condition_dim,
            "normalizer": {"low": self.normalizer.low.tolist(), "high": self.normalizer.high.tolist()},
            "step": self.step,
            "seed": self.seed,
            "data_sha256": self.data_sha256,
            **extra,
        }

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> CheckpointInfo:
        norm = record["normalizer"]
        return cls(
            run=RunConfig.from_dict(record["run"]),
            family=record["family"],
            env=record["env"],
            observation_dim=int(record["observation_dim"]),
            transition_dim=int(record["transition_dim"]),
            condition_dim=int(record["condition_dim"]),
            normalizer=LimitsNormalizer(np.asarray(norm["low"], np.float32), np.asarray(norm["high"], np.float32)),
            step=int(record["step"]),
            seed=int(record["seed"]),
            data_sha256=record["data_sha256"],
            navigation=None if record.get("navigation") is None else NavigationFacts.from_dict(record["navigation"]),
        )


def save_checkpoint(run_dir: Path, info: CheckpointInfo, state: TrainingState, inputs: list[dict[str, str]]) -> None:
    """Atomically (re)write the run folder with this state."""
    tensors, groups = _flatten_optimizer(state.optimizer)
    tensors["rng"] = state.rng
    with atomic_directory(Path(run_dir), CHECKPOINT_KIND, [Path(r["path"]) for r in inputs]) as tmp:
        save_file(state.model, tmp / "model.safetensors")
        save_file(state.ema, tmp / "ema.safetensors")
        save_file(tensors, tmp / "optimizer.safetensors")
        (tmp / "state.json").write_text(json.dumps({"step": state.step, "param_groups": groups}, indent=2) + "\n")
        if state.log:
            write_table(tmp / "train_log.parquet", {k: [row[k] for row in state.log] for k in state.log[0]})
        if state.objective:
            save_file(state.objective, tmp / OBJECTIVE_STATE_FILE)
        manifest = Manifest(CHECKPOINT_KIND, CHECKPOINT_SCHEMA_VERSION, "train", info.as_dict(), inputs)
        write_manifest(tmp, manifest)


def read_checkpoint_info(run_dir: Path) -> CheckpointInfo:
    """The manifest of a checkpoint, checked."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir, CHECKPOINT_KIND)
    check_schema(run_dir, manifest, CHECKPOINT_SCHEMA_VERSION)
    try:
        return CheckpointInfo.from_dict(manifest.config)
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{run_dir / 'manifest.json'}: malformed checkpoint config ({exc})") from None


def load_training_state(run_dir: Path) -> TrainingState:
    """The full training state of a checkpoint, for --resume."""
    run_dir = Path(run_dir)
    state_file = run_dir / "state.json"
    try:
        state = json.loads(state_file.read_text())
        step, groups = int(state["step"]), state["param_groups"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ArtifactError(f"{state_file}: not a valid training state ({type(exc).__name__}: {exc})") from None
    tensors = load_tensors(run_dir / "optimizer.safetensors")
    if "rng" not in tensors:
        raise ArtifactError(f"{run_dir / 'optimizer.safetensors'}: no 'rng' tensor; not a training state")
    rng = tensors.pop("rng")
    log_path = run_dir / "train_log.parquet"
    log = read_table(log_path).to_pylist() if log_path.exists() else []
    objective_path = run_dir / OBJECTIVE_STATE_FILE
    return TrainingState(
        step=step,
        model=load_tensors(run_dir / "model.safetensors"),
        ema=load_tensors(run_dir / "ema.safetensors"),
        optimizer=_unflatten_optimizer(tensors, groups),
        rng=rng,
        log=log,
        objective=load_tensors(objective_path) if objective_path.exists() else {},
    )


def load_ema_weights(run_dir: Path) -> dict[str, torch.Tensor]:
    """The EMA weights, the ones planning uses."""
    return load_tensors(Path(run_dir) / "ema.safetensors")


def load_tensors(file: Path) -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file; ArtifactError with one line when it is missing, truncated or corrupt."""
    try:
        return load_file(file)
    except (SafetensorError, OSError) as exc:
        raise ArtifactError(f"{file}: not a readable safetensors file ({exc})") from None


def check_weights(model: torch.nn.Module, weights: dict[str, torch.Tensor], file: Path) -> None:
    """Refuse, with one line, weights that do not fit `model` (a checkpoint of another architecture)."""
    expected = model.state_dict()
    missing = sorted(set(expected) - set(weights))
    unexpected = sorted(set(weights) - set(expected))
    resized = [name for name in expected if name in weights and weights[name].shape != expected[name].shape]
    if not (missing or unexpected or resized):
        return
    if resized:
        name = resized[0]
        example = f"e.g. {name} is {tuple(weights[name].shape)}, the model needs {tuple(expected[name].shape)}"
    else:
        example = f"e.g. {(missing or unexpected)[0]}"
    raise ArtifactError(
        f"{file}: weights of another architecture than the model its manifest describes ({len(resized)} of "
        f"another shape, {len(missing)} missing, {len(unexpected)} unexpected; {example})"
    )


def _flatten_optimizer(state_dict: dict[str, Any]) -> tuple[dict[str, torch.Tensor], list[dict[str, Any]]]:
    tensors = {
        f"state.{index}.{key}": value.detach().clone().contiguous()
        for index, per_param in state_dict["state"].items()
        for key, value in per_param.items()
    }
    return tensors, state_dict["param_groups"]


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], groups: list[dict[str, Any]]) -> dict[str, Any]:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in tensors.items():
        _, index, key = name.split(".", 2)
        state.setdefault(int(index), {})[key] = value
    return {"state": state, "param_groups": groups}
