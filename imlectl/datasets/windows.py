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
target), so its `timeouts` mark target changes and do not split it. Other datasets split at
`terminals | timeouts`.

`WindowOptions` holds the choices the paper's code makes per domain (kir-/mpc-imle `config/*_imle.py`,
Diffuser's `datasets/sequence.py`), the defaults of `data prepare d4rl`:
- Maze2D: limits normaliser; a segment also ends where the ball leaves the evaluation goal (Diffuser's
  `maze2d_set_terminals`: at the goal, within 0.5, at step t and not at t + 1), so no window leaves the goal.
- Locomotion: Gaussian normaliser (per-dimension mean and std, stored as the limits mean -/+ std, the same
  affine map); windows start at every step of an episode and those of a terminated episode run past its end
  into zero rows (Diffuser's `use_padding`; episodes that end by timeout are not padded, as Diffuser's
  1,000-step cap does for D4RL's 1,000-step timeouts); the return-to-go adds `termination_penalty` (-100) at
  the last step of a terminated episode (Diffuser's ValueDataset).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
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
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.datasets.d4rl.schema import read_raw_artifact
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.envs.maze2d.layouts import goal_cell, parse_layout
from imlectl.errors import ConfigError, DataError

WINDOWS_KIND = "windows"
WINDOWS_SCHEMA_VERSION = 1
register_kind(
    ArtifactKind(
        WINDOWS_KIND,
        WINDOWS_SCHEMA_VERSION,
        "D4RL training windows: normalised trajectories with window starts (`windows.hdf5`) and `index.parquet`",
        "imlectl.cli.inspectors:windows",
    )
)
WINDOWS_FILE = "windows.hdf5"
INDEX_FILE = "index.parquet"
RETURN_DISCOUNT = 0.99  # discount of the per-window return-to-go (paper's code, Diffuser's value target)
LOCOMOTION_ENVS = ("hopper", "walker2d", "halfcheetah")  # D4RL's locomotion families: windows conditioned on the start
CONDITIONINGS = ("start-goal", "start")  # what a window's condition holds (module docstring)
NORMALIZERS = ("limits", "gaussian")
MAZE2D_GOAL_RADIUS = 0.5  # Diffuser's maze2d_set_terminals threshold


@dataclass(frozen=True)
class WindowOptions:
    """How windows are cut and normalised (module docstring); `for_env` gives the paper's code's choice."""

    normalizer: str  # NORMALIZERS
    padding: bool  # windows of a terminated episode run past its end into zero rows
    split_at_goal_exit: bool  # Maze2D: a segment ends where the ball leaves the evaluation goal
    termination_penalty: float  # added to the reward of a terminated episode's last step, for the returns

    def __post_init__(self) -> None:
        if self.normalizer not in NORMALIZERS:
            raise ConfigError(f"`normalizer` must be one of {', '.join(NORMALIZERS)}, got {self.normalizer!r}")
        if not np.isfinite(self.termination_penalty):
            raise ConfigError(f"`termination_penalty` must be finite, got {self.termination_penalty}")

    @classmethod
    def for_env(cls, env: str) -> WindowOptions:
        """The paper's code's options for a dataset: locomotion or Maze2D (module docstring)."""
        if window_conditioning(env) == "start":
            return cls(normalizer="gaussian", padding=True, split_at_goal_exit=False, termination_penalty=-100.0)
        return cls(
            normalizer="limits", padding=False, split_at_goal_exit=env.startswith("maze2d"), termination_penalty=0.0
        )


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


def goal_exit_breaks(observations: np.ndarray, env: str) -> np.ndarray:
    """`breaks[t]` where the ball is within MAZE2D_GOAL_RADIUS of the maze's goal at step t and not at t + 1."""
    maze = env.removeprefix("maze2d-").rsplit("-v", 1)[0]
    goal = np.asarray(goal_cell(parse_layout(maze)), dtype=np.float64)
    at_goal = np.linalg.norm(observations[:, :2] - goal, axis=1) <= MAZE2D_GOAL_RADIUS
    breaks = np.zeros(len(observations), bool)
    breaks[:-1] = at_goal[:-1] & ~at_goal[1:]
    return breaks


def fit_normalizer(rows: np.ndarray, kind: str) -> LimitsNormalizer:
    """Limits (min, max) or Gaussian (mean -/+ std, so that normalising gives (x - mean) / std) of (N, D) rows."""
    if kind == "limits":
        return LimitsNormalizer.fit(rows)
    mean, std = rows.mean(axis=0, dtype=np.float64), np.maximum(rows.std(axis=0, dtype=np.float64), 1e-6)
    return LimitsNormalizer(low=(mean - std).astype(np.float32), high=(mean + std).astype(np.float32))


def build_windows(
    arrays: dict[str, np.ndarray], env: str, horizon: int, stride: int, options: WindowOptions | None = None
) -> dict[str, Any]:
    """Normalise the rows and enumerate window starts; raises DataError when no segment is long enough.

    `options` defaults to `WindowOptions.for_env(env)`. With padding the returned rows hold each terminated
    episode followed by H - 1 zero rows (normalised), and `starts` index those padded rows.
    """
    if horizon <= 0 or stride <= 0:
        raise ConfigError(f"`horizon` and `stride` must be > 0, got {horizon} and {stride}")
    options = options or WindowOptions.for_env(env)
    observations, actions = arrays["observations"], arrays["actions"]
    rows = np.concatenate([observations, actions], axis=1).astype(np.float32)
    terminals = arrays["terminals"].astype(bool)
    breaks = terminals.copy() if env.startswith("maze2d") else terminals | arrays["timeouts"]
    if options.split_at_goal_exit:
        if not env.startswith("maze2d"):
            raise ConfigError(f"`split_at_goal_exit` is for Maze2D data, not {env}")
        breaks |= goal_exit_breaks(observations, env)
    bounds = segment_bounds(len(rows), breaks)
    rewards = arrays["rewards"].astype(np.float64).copy()
    ended = [b - 1 for a, b in bounds if terminals[b - 1]]
    rewards[ended] += options.termination_penalty
    returns = discounted_return_to_go(rewards, bounds, RETURN_DISCOUNT)
    normalizer = fit_normalizer(rows, options.normalizer)
    pieces, starts, first_steps, segment_ids, offset = [], [], [], [], 0
    for i, (a, b) in enumerate(bounds):
        padded = options.padding and terminals[b - 1]
        last_start = b - 1 if padded else b - horizon
        local = np.arange(a, last_start + 1, stride)
        pieces.append(rows[a:b])
        if padded:
            pieces.append(np.zeros((horizon - 1, rows.shape[1]), np.float32))
        starts.append(offset + local - a)
        first_steps.append(local)
        segment_ids.append(np.full(len(local), i))
        offset += b - a + (horizon - 1 if padded else 0)
    if not sum(len(s) for s in starts):
        longest = max(b - a for a, b in bounds)
        raise DataError(f"`horizon` {horizon} is longer than every segment of the data (longest {longest} steps)")
    first_step = np.concatenate(first_steps).astype(np.int64)
    return {
        "return_to_go": returns[first_step],
        "rows": normalizer.normalize(np.concatenate(pieces)),
        "starts": np.concatenate(starts).astype(np.int64),
        "segments": np.concatenate(segment_ids).astype(np.int64),
        "normalizer": normalizer,
        "observation_dim": int(observations.shape[1]),
        "num_segments": len(bounds),
        "options": options,
    }


def prepare_d4rl_windows(
    raw: Path, out: Path, horizon: int, stride: int = 1, options: WindowOptions | None = None
) -> Path:
    """`imlectl data prepare d4rl`: raw trajectories artifact -> windows artifact (options: `build_windows`)."""
    manifest, arrays = read_raw_artifact(raw)
    env = str(manifest.config.get("env", "unknown"))
    built = build_windows(arrays, env, horizon, stride, options)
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
            **asdict(built["options"]),
            "return_discount": RETURN_DISCOUNT,
            "num_windows": len(built["starts"]),
            "num_segments": built["num_segments"],
        }
        inputs = [input_record(raw)]
        write_manifest(tmp, Manifest(WINDOWS_KIND, WINDOWS_SCHEMA_VERSION, "data prepare d4rl", config, inputs))
    return Path(out)


def load_windows(path: Path, weights: Path | None = None) -> WindowSet:
    """Read a windows artifact (and optionally a weights table keyed by window_id); DataError, naming the file,
    for contents that break the artifact's invariants (`check_window_contents`)."""
    path = Path(path)
    manifest = read_manifest(path, WINDOWS_KIND)
    check_schema(path, manifest, WINDOWS_SCHEMA_VERSION)
    arrays = read_arrays(path / WINDOWS_FILE, ["trajectories", "starts", "normalizer/low", "normalizer/high"])
    horizon = config_value(path, manifest, "horizon", int)
    observation_dim = config_value(path, manifest, "observation_dim", int)
    check_window_contents(path / WINDOWS_FILE, arrays, horizon, observation_dim)
    starts = arrays["starts"]
    conditioning = str(manifest.config.get("conditioning", "start-goal"))  # older artifacts: Maze2D only
    if conditioning not in CONDITIONINGS:
        raise DataError(f"{path}: unknown conditioning {conditioning!r}; known: {', '.join(CONDITIONINGS)}")
    returns = _window_returns(path / INDEX_FILE, len(starts))
    per_window = None if weights is None else load_window_weights(weights, len(starts))
    return WindowSet(
        trajectories=arrays["trajectories"],
        starts=starts,
        horizon=horizon,
        observation_dim=observation_dim,
        normalizer=LimitsNormalizer(arrays["normalizer/low"], arrays["normalizer/high"]),
        env=config_value(path, manifest, "env", str),
        weights=per_window,
        conditioning=conditioning,
        returns=returns,
    )


def check_window_contents(file: Path, arrays: dict[str, np.ndarray], horizon: int, observation_dim: int) -> None:
    """DataError naming `file` unless: trajectories are a finite float (T, D) array with D > observation_dim >= 1,
    starts an integer (N,) array, N >= 1, with every window [start, start + horizon) inside the rows, and the
    normaliser's low and high finite (D,) arrays."""
    rows, starts = arrays["trajectories"], arrays["starts"]
    if rows.ndim != 2 or not np.issubdtype(rows.dtype, np.floating) or not 1 <= observation_dim < rows.shape[1]:
        raise DataError(
            f"{file}: trajectories must be a float (T, D) array with D > observation_dim ({observation_dim}), "
            f"got {rows.dtype} {rows.shape}"
        )
    bad = ~np.isfinite(rows)
    if bad.any():
        raise DataError(
            f"{file}: trajectories hold {int(bad.sum())} non-finite values (first in row {bad.any(1).argmax()})"
        )
    if starts.ndim != 1 or not np.issubdtype(starts.dtype, np.integer) or not len(starts):
        raise DataError(f"{file}: starts must be a non-empty integer (N,) array, got {starts.dtype} {starts.shape}")
    if horizon <= 0 or starts.min() < 0 or starts.max() + horizon > len(rows):
        raise DataError(
            f"{file}: window starts must lie in [0, {len(rows) - horizon}] for {len(rows)} rows and horizon "
            f"{horizon}, found {starts.min()}..{starts.max()}"
        )
    for name in ("normalizer/low", "normalizer/high"):
        value = arrays[name]
        if value.shape != (rows.shape[1],) or not np.isfinite(value).all():
            raise DataError(f"{file}: {name} must be {rows.shape[1]} finite values, got shape {value.shape}")


def _window_returns(file: Path, count: int) -> np.ndarray:
    """Each window's return_to_go from index.parquet, which must list window ids 0..count - 1 once each."""
    index = read_table(file, required=("window_id", "return_to_go"))
    ids = index.column("window_id").to_numpy()
    values = index.column("return_to_go").to_numpy()
    if len(ids) != count or not np.array_equal(np.sort(ids), np.arange(count)):
        raise DataError(f"{file}: must list window ids 0..{count - 1} once each, found {len(ids)} rows")
    if not np.isfinite(values).all():
        raise DataError(f"{file}: return_to_go holds non-finite values")
    returns = np.empty(count, dtype=np.float32)
    returns[ids] = values
    return returns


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
