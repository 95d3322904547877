"""Training windows from a raw D4RL-format artifact.

A window is H consecutive steps `[observation, action]` of one segment, normalised per dimension. Its
condition is (first observation, last observation), the start and the goal, as in Diffuser's GoalDataset
(janner2022diffuser, `diffuser/datasets/sequence.py`); on the locomotion datasets (hopper, walker2d,
halfcheetah) it is the first observation alone, as in Diffuser's SequenceDataset and the paper's locomotion
planner (conditioned on the current state). The artifact stores the normalised segments once
(`windows.hdf5`) and each window as a start offset with its discounted return-to-go, from its first step to
the end of its segment (Diffuser's ValueDataset target, discount 0.99; `index.parquet`): a million
overlapping windows cost 24 MB instead of 3 GB, and training gathers them from tensors in memory.

Segments: Maze2D data is one run of a ball that is never reset (D4RL's generator only changes the
target), so its `timeouts` mark target changes and do not split it; windows may span a target change, as
in Diffuser. Other datasets split at `terminals | timeouts`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import lfilter

from imlectl.artifacts import (
    Manifest,
    atomic_directory,
    input_record,
    read_arrays,
    read_manifest,
    read_table,
    write_arrays,
    write_manifest,
    write_table,
)
from imlectl.artifacts.manifest import check_schema, config_value
from imlectl.datasets.d4rl.schema import read_raw_artifact
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError, DataError

WINDOWS_KIND = "windows"
WINDOWS_SCHEMA_VERSION = 1
WINDOWS_FILE = "windows.hdf5"
INDEX_FILE = "index.parquet"
RETURN_DISCOUNT = 0.99  # discount of the per-window return-to-go (paper's code, Diffuser's value target)
LOCOMOTION_ENVS = ("hopper", "walker2d", "halfcheetah")  # D4RL's locomotion families: windows conditioned on the start
CONDITIONINGS = ("start-goal", "start")  # what a window's condition holds (module docstring)


def window_conditioning(env: str) -> str:
    """ "start" for a locomotion dataset (hopper-medium-v2, ...), "start-goal" for every other (Maze2D)."""
    return "start" if env.split("-")[0] in LOCOMOTION_ENVS else "start-goal"


@dataclass(frozen=True)
class WindowSet:
    """Prepared windows, ready for training and planning."""

    trajectories: np.ndarray  # (T, D) normalised [observation, action] rows of all segments, concatenated
    starts: np.ndarray  # (N,) int64 row of each window's first step
    horizon: int  # H
    observation_dim: int  # the first observation_dim columns of a row are the observation
    normalizer: LimitsNormalizer  # over the D columns
    env: str  # e.g. "maze2d-umaze-v1"
    weights: np.ndarray | None = None  # (N,) per-window loss weights, or None
    conditioning: str = "start-goal"  # CONDITIONINGS: (first, last observation), or the first alone
    returns: np.ndarray | None = None  # (N,) discounted return-to-go from each window's first step

    @property
    def transition_dim(self) -> int:
        return int(self.trajectories.shape[1])

    @property
    def condition_dim(self) -> int:
        return self.observation_dim if self.conditioning == "start" else 2 * self.observation_dim


def segment_bounds(count: int, breaks: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each segment, where `breaks[t]` ends a segment after step t."""
    ends = np.flatnonzero(breaks[:-1]) + 1
    edges = [0, *ends.tolist(), count]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def discounted_return_to_go(rewards: np.ndarray, bounds: list[tuple[int, int]], discount: float) -> np.ndarray:
    """sum_k discount^k r[t + k] within each segment, for every step t."""
    out = np.empty(len(rewards), dtype=np.float64)
    for a, b in bounds:
        out[a:b] = lfilter([1.0], [1.0, -discount], rewards[a:b][::-1])[::-1]
    return out


def build_windows(arrays: dict[str, np.ndarray], env: str, horizon: int, stride: int) -> dict[str, Any]:
    """Normalise the rows and enumerate window starts; raises DataError when no segment is long enough."""
    if horizon <= 0 or stride <= 0:
        raise ConfigError(f"--horizon and --stride must be > 0, got {horizon} and {stride}")
    observations, actions = arrays["observations"], arrays["actions"]
    rows = np.concatenate([observations, actions], axis=1).astype(np.float32)
    if env.startswith("maze2d"):
        breaks = arrays["terminals"].copy()
    else:
        breaks = arrays["terminals"] | arrays["timeouts"]
    bounds = segment_bounds(len(rows), breaks)
    longest = max(b - a for a, b in bounds)
    if horizon > longest:
        raise DataError(f"--horizon {horizon} is longer than every segment of the data (longest {longest} steps)")
    starts = [np.arange(a, b - horizon + 1, stride) for a, b in bounds if b - a >= horizon]
    segment_ids = [np.full(len(s), i) for i, s in enumerate(starts)]
    normalizer = LimitsNormalizer.fit(rows)
    window_starts = np.concatenate(starts).astype(np.int64)
    returns = discounted_return_to_go(arrays["rewards"].astype(np.float64), bounds, RETURN_DISCOUNT)
    return {
        "return_to_go": returns[window_starts],
        "rows": normalizer.normalize(rows),
        "starts": window_starts,
        "segments": np.concatenate(segment_ids).astype(np.int64),
        "normalizer": normalizer,
        "observation_dim": int(observations.shape[1]),
        "num_segments": len(bounds),
    }


def prepare_d4rl_windows(raw: Path, out: Path, horizon: int, stride: int = 1) -> Path:
    """`imlectl data prepare d4rl`: raw trajectories artifact -> windows artifact."""
    manifest, arrays = read_raw_artifact(raw)
    env = str(manifest.config.get("env", "unknown"))
    built = build_windows(arrays, env, horizon, stride)
    conditioning = window_conditioning(env)
    with atomic_directory(Path(out), WINDOWS_KIND, [raw]) as tmp:
        write_arrays(
            tmp / WINDOWS_FILE,
            {
                "trajectories": built["rows"],
                "starts": built["starts"],
                "normalizer/low": built["normalizer"].low,
                "normalizer/high": built["normalizer"].high,
            },
        )
        write_table(
            tmp / INDEX_FILE,
            {
                "window_id": np.arange(len(built["starts"])),
                "segment": built["segments"],
                "start": built["starts"],
                "return_to_go": built["return_to_go"],
            },
        )
        config = {
            "env": env,
            "horizon": horizon,
            "stride": stride,
            "observation_dim": built["observation_dim"],
            "action_dim": int(arrays["actions"].shape[1]),
            "row_layout": "observation, action",
            "condition": "first observation" if conditioning == "start" else "first and last observation",
            "conditioning": conditioning,
            "normalizer": "limits",
            "return_discount": RETURN_DISCOUNT,
            "num_windows": len(built["starts"]),
            "num_segments": built["num_segments"],
        }
        inputs = [input_record(raw)]
        write_manifest(tmp, Manifest(WINDOWS_KIND, WINDOWS_SCHEMA_VERSION, "data prepare d4rl", config, inputs))
    return Path(out)


def load_windows(path: Path, weights: Path | None = None) -> WindowSet:
    """Read a windows artifact (and optionally a weights table keyed by window_id)."""
    path = Path(path)
    manifest = read_manifest(path, WINDOWS_KIND)
    check_schema(path, manifest, WINDOWS_SCHEMA_VERSION)
    arrays = read_arrays(path / WINDOWS_FILE, ["trajectories", "starts", "normalizer/low", "normalizer/high"])
    starts = arrays["starts"]
    per_window = None if weights is None else load_window_weights(weights, len(starts))
    conditioning = str(manifest.config.get("conditioning", "start-goal"))  # older artifacts: Maze2D only
    if conditioning not in CONDITIONINGS:
        raise DataError(f"{path}: unknown conditioning {conditioning!r}; known: {', '.join(CONDITIONINGS)}")
    index = read_table(path / INDEX_FILE, required=("window_id", "return_to_go"))
    returns = np.empty(len(starts), dtype=np.float32)
    returns[index.column("window_id").to_numpy()] = index.column("return_to_go").to_numpy()
    return WindowSet(
        trajectories=arrays["trajectories"],
        starts=starts,
        horizon=config_value(path, manifest, "horizon", int),
        observation_dim=config_value(path, manifest, "observation_dim", int),
        normalizer=LimitsNormalizer(arrays["normalizer/low"], arrays["normalizer/high"]),
        env=config_value(path, manifest, "env", str),
        weights=per_window,
        conditioning=conditioning,
        returns=returns,
    )


def load_window_weights(path: Path, count: int) -> np.ndarray:
    """Per-window weights from a Parquet table with columns window_id, weight (a file or a weights artifact)."""
    path = Path(path)
    file = path / "weights.parquet" if path.is_dir() else path
    table = read_table(file, required=("window_id", "weight"))
    ids = table.column("window_id").to_numpy()
    values = table.column("weight").to_numpy().astype(np.float32)
    if len(ids) != count or not np.array_equal(np.sort(ids), np.arange(count)):
        raise DataError(f"{file}: weights must cover window ids 0..{count - 1} exactly once, found {len(ids)} rows")
    if not np.all(np.isfinite(values)) or (values < 0).any():
        raise DataError(f"{file}: weights must be finite and >= 0")
    out = np.empty(count, dtype=np.float32)
    out[ids] = values
    return out
