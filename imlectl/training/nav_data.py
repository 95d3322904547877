"""Navigation training data: `eth-ucy-windows` (train split) -> tensors for the one training loop.

Paper: imle_gmpc.tex sections IV-C/IV-D, V-B (trajectories conditioned by FiLM on the ego state, the goal and
the neighbours). A window's trajectory is the ego's future single-integrator controls u_0..u_{H-1} (H, 2);
positions follow by p = p_0 + cumsum(dt u). Frame: ego-centric by translation only (the current ego position
is the origin); it is NOT rotated, so controls stay in world axes (the augmented copies already rotate whole
scenes, which teaches every heading).

Condition layout (`NavLayout`), flattened, C = 4 + 5 M + 2 P:
  [ego velocity (2), goal - p_0 (2),
   M nearest neighbours (nearest first) x (relative position (2), relative velocity (2), present (1)),
   P past ego positions relative to p_0 (oldest first, 2 each)]
Absent neighbour slots are zeros with present = 0. Both trajectories and conditions are normalised per
dimension to [-1, 1] with a `LimitsNormalizer` fitted on the train split; the checkpoint stores both.

Deviation: the paper does not give its conditioning vector; this layout (and M, P) is ours.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from imlectl.artifacts import read_arrays, read_manifest, read_table
from imlectl.datasets.eth_ucy.prepare import WINDOWS_KIND as NAV_WINDOWS_KIND
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError, DataError

NAV_ENV: Final[str] = "eth-ucy"
DEFAULT_NEIGHBOURS: Final[int] = 8  # M nearest neighbours in the condition (the paper's peers' code uses 8)
DEFAULT_HISTORY: Final[int] = 4  # P past ego positions in the condition (1.6 s at dt 0.4)


@dataclass(frozen=True)
class NavLayout:
    """What the condition vector holds and the time grid of the trajectories."""

    horizon: int  # H future steps
    dt_s: float  # seconds per step
    max_neighbours: int = DEFAULT_NEIGHBOURS  # M neighbour slots
    history: int = DEFAULT_HISTORY  # P past ego positions (0: none)

    @property
    def condition_dim(self) -> int:
        return 4 + 5 * self.max_neighbours + 2 * self.history

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> NavLayout:
        return cls(
            horizon=int(record["horizon"]),
            dt_s=float(record["dt_s"]),
            max_neighbours=int(record["max_neighbours"]),
            history=int(record["history"]),
        )


def nav_condition(
    layout: NavLayout,
    ego_state: np.ndarray,
    goal: np.ndarray,
    neighbours: np.ndarray,
    neighbour_mask: np.ndarray,
    ego_history: np.ndarray | None = None,
) -> np.ndarray:
    """Raw (unnormalised) condition vectors (B, C).

    ego_state (B, 4) x, y, vx, vy; goal (B, 2); neighbours (B, N, 4) current states; neighbour_mask (B, N) bool;
    ego_history (B, P' + 1, 4) ending at the current state (needed when layout.history > 0; padded by repeating
    the oldest row when shorter). All in world metres; the result is ego-centric.
    """
    ego_state = np.asarray(ego_state, np.float32)
    batch = ego_state.shape[0]
    origin = ego_state[:, :2]
    rel = neighbours[..., :2] - origin[:, None]
    dist = np.where(neighbour_mask, np.linalg.norm(rel, axis=-1), np.inf)
    order = np.argsort(dist, axis=1, kind="stable")[:, : layout.max_neighbours]
    rows = np.arange(batch)[:, None]
    slots = np.zeros((batch, layout.max_neighbours, 5), np.float32)
    count = order.shape[1]
    present = neighbour_mask[rows, order]
    slots[:, :count, :2] = np.where(present[..., None], rel[rows, order], 0.0)
    rel_vel = neighbours[rows, order, 2:] - ego_state[:, None, 2:]
    slots[:, :count, 2:4] = np.where(present[..., None], rel_vel, 0.0)
    slots[:, :count, 4] = present
    parts = [ego_state[:, 2:], goal - origin, slots.reshape(batch, -1)]
    if layout.history > 0:
        if ego_history is None:
            raise ValueError(f"the condition layout needs {layout.history} past ego positions")
        past = ego_history[:, :-1, :2]
        if past.shape[1] < layout.history:
            pad = np.repeat(ego_history[:, :1, :2], layout.history - past.shape[1], axis=1)
            past = np.concatenate([pad, past], axis=1)
        parts.append((past[:, -layout.history :] - origin[:, None]).reshape(batch, -1))
    return np.concatenate(parts, axis=1).astype(np.float32)


@dataclass
class NavWindowTensors:
    """Normalised navigation windows; `batch(idx)` -> (controls (B, H, 2), conditions (B, C), weights (B,))."""

    trajectories: torch.Tensor  # (N, H, 2) normalised controls
    conditions: torch.Tensor  # (N, C) normalised
    weights: torch.Tensor  # (N,)
    layout: NavLayout
    normalizer: LimitsNormalizer  # over the 2 control dims
    condition_normalizer: LimitsNormalizer  # over the C condition dims
    observation_dim: int = 4  # the ego state (x, y, vx, vy) a planner observes

    def __len__(self) -> int:
        return int(self.trajectories.shape[0])

    def batch(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.trajectories[idx], self.conditions[idx], self.weights[idx]

    def checkpoint_facts(self) -> dict[str, Any]:
        """The navigation facts a planner needs, for `CheckpointInfo.navigation`."""
        norm = self.condition_normalizer
        return {
            "layout": self.layout.as_dict(),
            "condition_normalizer": {"low": norm.low.tolist(), "high": norm.high.tolist()},
            "trajectory": "ego-centric (translated, not rotated) single-integrator controls u_0..u_{H-1}",
        }


def read_nav_windows(path: Path, split: str | None = None) -> tuple[dict[str, np.ndarray], Any, dict[str, Any]]:
    """(arrays, index table as pandas, manifest config) of an `eth-ucy-windows` artifact, optionally one split."""
    path = Path(path)
    manifest = read_manifest(path, NAV_WINDOWS_KIND)
    index = read_table(path / "index.parquet", required=("window_id", "split")).to_pandas()
    arrays = read_arrays(path / "windows.hdf5")
    if split is not None:
        keep = (index.split == split).to_numpy()
        if not keep.any():
            raise DataError(f"{path}: no {split} windows")
        arrays = {name: value[keep] for name, value in arrays.items()}
        index = index[keep].reset_index(drop=True)
    return arrays, index, manifest.config


def load_nav_tensors(
    data: Path,
    horizon: int,
    weights: Path | None = None,
    max_neighbours: int = DEFAULT_NEIGHBOURS,
    history: int = DEFAULT_HISTORY,
) -> NavWindowTensors:
    """Train-split tensors of an `eth-ucy-windows` artifact, with optional per-window weights (a `weights` artifact)."""
    arrays, index, config = read_nav_windows(data, "train")
    if int(config["horizon"]) != horizon:
        raise ConfigError(
            f"{data}: windows have horizon {config['horizon']}, the preset needs {horizon}; "
            f"re-run `imlectl data prepare eth-ucy` with --horizon {horizon}"
        )
    history = min(history, int(config["history"]))
    layout = NavLayout(horizon=horizon, dt_s=float(config["dt_s"]), max_neighbours=max_neighbours, history=history)
    state = arrays["ego/state"]
    cond = nav_condition(
        layout,
        state,
        arrays["ego/goal"],
        arrays["neighbours/history"][:, :, -1],
        arrays["neighbours/mask"].astype(bool),
        arrays["ego/history"],
    )
    controls = arrays["ego/controls"].astype(np.float32)
    traj_norm = LimitsNormalizer.fit(controls.reshape(-1, 2))
    cond_norm = LimitsNormalizer.fit(cond)
    weight = np.ones(len(index), np.float32)
    if weights is not None:
        table = read_table(Path(weights) / "weights.parquet", required=("window_id", "weight")).to_pandas()
        lookup = dict(zip(table.window_id.to_numpy(), table.weight.to_numpy(), strict=True))
        missing = [int(i) for i in index.window_id if i not in lookup]
        if missing:
            raise DataError(f"{weights}: no weight for {len(missing)} train window(s) of {data} (first {missing[0]})")
        weight = np.array([lookup[i] for i in index.window_id], np.float32)
    return NavWindowTensors(
        trajectories=torch.from_numpy(traj_norm.normalize(controls)),
        conditions=torch.from_numpy(cond_norm.normalize(cond)),
        weights=torch.from_numpy(weight),
        layout=layout,
        normalizer=traj_norm,
        condition_normalizer=cond_norm,
    )
