"""The navigation condition: what a navigation generator is conditioned on, and its layout.

Paper: imle_gmpc.tex sections IV-C/IV-D, V-B (trajectories conditioned by FiLM on the ego state, the goal and
the neighbours). Frame: ego-centric by translation only (the current ego position is the origin); it is NOT
rotated, so controls stay in world axes (the augmented copies already rotate whole scenes, which teaches every
heading).

Condition layout (`NavLayout`), flattened, C = 4 + 5 M + 2 P:
  [ego velocity (2), goal - p_0 (2),
   M nearest neighbours (nearest first) x (relative position (2), relative velocity (2), present (1)),
   P past ego positions relative to p_0 (oldest first, 2 each)]
Absent neighbour slots are zeros with present = 0. Training (imlectl/training/nav_data.py) and the planners
(imlectl/planners/imle_nav.py) build it with `nav_condition`.

Deviation: the paper does not give its conditioning vector; this layout (and M, P) is ours.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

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
