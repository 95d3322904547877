"""CBF/CLF labels of navigation windows (formulas: imlectl.control.cbf and .clf; paper IV-D, V-B).

The ego is a single integrator: p_0 is its current position, p_1..p_H its future, and the controls are
u_t = (p_{t+1} - p_t) / dt, so p = p_0 + cumsum(dt u) holds exactly. Goal g = p_H. Every neighbour is
an obstacle twice: as the constant-velocity prediction from its current state (how planners see it,
paper V-B) and as its ground-truth future (how collisions are judged).

Per window and step (t = 1..H for positions, t = 0..H-1 for the residuals, which pair p_t with u_t):
- `barrier_{cv,gt}` (N, M, H): h = ||p_t - p_o,t||^2 - r^2 at r = `safety_radius_m` (1 m);
- `clearance_{cv,gt}` (N, H): distance to the nearest neighbour at step t;
- `cbf_residual_{cv,gt}` (N, M, H): c_t = 2 (p_t - p_o,t) . (u_t - u_o,t) + h_t, a = 1, with
  u_o,t = v_o (prediction) or (p_o,t+1 - p_o,t) / dt (ground truth, where both steps are known);
- `lyapunov`, `clf_residual` (N, H): V = ||p_t - g||^2, c_t = -(2 (p_t - g) . u_t + 0.5 V).
Entries with no neighbour (padding, or a neighbour not yet / no longer tracked) are NaN.

Per window: min clearance (ground truth and prediction), collision flags at 0.5 / 0.7 / 1.0 m (ground
truth), and the safety return R = sum over steps and neighbours of min(c_t, 0) for the ground-truth
residuals at r = 1 m (every neighbour weighted 1; R <= 0, and R = 0 when the CBF condition holds
throughout). `safety_return_cv` is the same with the prediction; `clf_return` the sum of min(c_t, 0) of
the CLF residuals.
"""

from __future__ import annotations

import numpy as np

from imlectl.control.cbf import (
    barrier,
    cbf_penalty,
    cbf_residual,
    constant_velocity_prediction,
    min_clearance,
    step_clearance,
)
from imlectl.control.clf import clf_penalty, clf_residual, lyapunov
from imlectl.datasets.eth_ucy.config import PrepareConfig
from imlectl.datasets.eth_ucy.extract import Windows


def ego_controls(windows: Windows, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(positions p_0..p_H (N, H+1, 2), controls u_0..u_{H-1} (N, H, 2))."""
    positions = np.concatenate([windows.ego_history[:, -1:, :2], windows.ego_future[..., :2]], axis=1)
    return positions, np.diff(positions, axis=1) / dt


def neighbour_prediction(windows: Windows, horizon: int, dt: float) -> np.ndarray:
    """Constant-velocity positions p_o,1..p_o,H (N, M, H, 2) from each neighbour's current state."""
    current = windows.neighbour_history[:, :, -1]
    return constant_velocity_prediction(current[..., :2], current[..., 2:], horizon, dt)


def label_windows(windows: Windows, config: PrepareConfig) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(per-step label arrays, per-window label columns) of `windows`."""
    dt, radius, horizon = config.dt_s, config.safety_radius_m, config.horizon
    positions, controls = ego_controls(windows, dt)
    goal = positions[:, -1]
    present = windows.neighbour_mask
    current = windows.neighbour_history[:, :, -1]

    cv_future = neighbour_prediction(windows, horizon, dt)
    cv_mask = np.repeat(present[..., None], horizon, axis=-1)
    gt_future = windows.neighbour_future[..., :2]
    gt_mask = windows.neighbour_future_mask & present[..., None]

    # residuals pair p_t with u_t, t = 0..H-1
    cv_path = np.concatenate([current[:, :, None, :2], cv_future], axis=2)
    cv_controls = np.repeat(current[:, :, None, 2:], horizon, axis=2)
    gt_path = np.concatenate([current[:, :, None, :2], gt_future], axis=2)
    gt_known = np.concatenate([present[..., None], gt_mask], axis=2)
    gt_controls = np.diff(gt_path, axis=2) / dt
    gt_residual_mask = gt_known[..., :-1] & gt_known[..., 1:]
    start = positions[:, :-1]
    residual_cv = cbf_residual(start, controls, cv_path[:, :, :-1], cv_controls, radius)
    residual_gt = cbf_residual(start, controls, gt_path[:, :, :-1], gt_controls, radius)

    future = positions[:, 1:]
    min_gt = min_clearance(future, gt_future, gt_mask)
    steps = {
        "barrier_cv": _nan(barrier(future, cv_future, radius), cv_mask),
        "barrier_gt": _nan(barrier(future, gt_future, radius), gt_mask),
        "clearance_cv": step_clearance(future, cv_future, cv_mask),
        "clearance_gt": step_clearance(future, gt_future, gt_mask),
        "cbf_residual_cv": _nan(residual_cv, cv_mask),
        "cbf_residual_gt": _nan(residual_gt, gt_residual_mask),
        "lyapunov": lyapunov(start, goal),
        "clf_residual": clf_residual(start, controls, goal),
    }
    columns = {
        "num_neighbours": present.sum(-1).astype(np.int64),
        "goal_distance_m": np.linalg.norm(goal - positions[:, 0], axis=-1),
        "min_clearance_gt_m": min_gt,
        "min_clearance_cv_m": min_clearance(future, cv_future, cv_mask),
        **{collision_column(r): min_gt < r for r in config.collision_radii_m},
        "safety_return": cbf_penalty(residual_gt, gt_residual_mask),
        "safety_return_cv": cbf_penalty(residual_cv, cv_mask),
        "clf_return": clf_penalty(steps["clf_residual"]),
    }
    return steps, columns


def collision_column(radius: float) -> str:
    """Index column of the collision flag at `radius` metres: 0.5 -> 'collision_0p5m'."""
    return f"collision_{radius:.1f}".replace(".", "p") + "m"


def _nan(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.where(mask, values, np.nan)
