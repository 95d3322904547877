"""Control barrier functions (CBF) of a single-integrator robot against moving obstacles (pedestrians).

Follows CoBL-Diffusion (Mizuta & Leung, "CoBL-Diffusion: Diffusion-Based Conditional Robot Planning in
Dynamic Environments Using Control Barrier and Lyapunov Functions", IROS 2024), which the paper (IMLE-GMPC,
sections IV-D and V-B) uses as its safety cost:

- barrier `h = ||p - p_o||^2 - r^2` (negative exactly when the robot is inside radius r of the obstacle);
- residual of the CBF condition `dh/dt + a h >= 0` for p' = u, p_o' = u_o:
  `c_t = 2 (p - p_o) . (u - u_o) + a h`, a = 1 by default;
- penalty: the negative parts of c_t, the k worst obstacles of each step weighted k, k-1, ..., 1, summed
  over time (CoBL's guidance objective; with `worst_k=None` every obstacle has weight 1).

Pedestrians are predicted as constant-velocity obstacles while planning (paper V-B).

Shapes: T steps, M obstacles, any leading batch dims `...`; positions and controls have a last dim of 2.
Every function takes numpy arrays or torch tensors (differentiable) and returns the same kind.
Deviation: none in the formulas; the masks (obstacles absent at some steps) are ours.
"""

from __future__ import annotations

from imlectl.control._ops import Array, amin, negative_part, sort_last_but_one, time_steps, where

CBF_ALPHA: float = 1.0  # class-K gain a of the CBF condition (CoBL, paper)


def constant_velocity_prediction(position: Array, velocity: Array, horizon: int, dt: float) -> Array:
    """Obstacle positions `p + k dt v` for k = 1..horizon: (..., 2), (..., 2) -> (..., horizon, 2)."""
    steps = time_steps(position, horizon, dt)
    return position[..., None, :] + steps[:, None] * velocity[..., None, :]


def barrier(position: Array, obstacles: Array, radius: float) -> Array:
    """h = ||p - p_o||^2 - r^2: robot (..., T, 2), obstacles (..., M, T, 2) -> (..., M, T)."""
    diff = position[..., None, :, :] - obstacles
    return (diff * diff).sum(-1) - radius**2


def cbf_residual(
    position: Array,
    control: Array,
    obstacles: Array,
    obstacle_controls: Array,
    radius: float,
    alpha: float = CBF_ALPHA,
) -> Array:
    """c_t = 2 (p - p_o) . (u - u_o) + a h; >= 0 where the CBF condition holds.

    position, control (..., T, 2); obstacles, obstacle_controls (..., M, T, 2) -> (..., M, T).
    """
    diff = position[..., None, :, :] - obstacles
    h = (diff * diff).sum(-1) - radius**2
    return 2.0 * (diff * (control[..., None, :, :] - obstacle_controls)).sum(-1) + alpha * h


def cbf_penalty(residual: Array, mask: Array | None = None, worst_k: int | None = None) -> Array:
    """Sum over time of the negative parts of the residuals (<= 0; 0 means the condition always holds).

    residual (..., M, T), mask (..., M, T) bool (False entries count as satisfied, NaNs there are ignored)
    -> (...,). With `worst_k`, each step counts only its k most negative obstacles, weighted k..1.
    """
    violation = negative_part(residual if mask is None else where(mask, residual, 0.0))
    if worst_k is None:
        return violation.sum((-2, -1))
    ranked = sort_last_but_one(violation)[..., :worst_k, :]  # most negative first
    k = ranked.shape[-2]
    weights = (k + 1.0) - time_steps(ranked, k, 1.0)  # k, k-1, ..., 1
    return (ranked * weights[:, None]).sum((-2, -1))


def distances(position: Array, obstacles: Array) -> Array:
    """||p - p_o||: robot (..., T, 2), obstacles (..., M, T, 2) -> (..., M, T)."""
    diff = position[..., None, :, :] - obstacles
    return (diff * diff).sum(-1) ** 0.5


def step_clearance(position: Array, obstacles: Array, mask: Array) -> Array:
    """Distance to the nearest present obstacle at each step: (..., T, 2), (..., M, T, 2), (..., M, T) -> (..., T).

    +inf at steps where no obstacle is present.
    """
    return amin(where(mask, distances(position, obstacles), float("inf")), (-2,))


def min_clearance(position: Array, obstacles: Array, mask: Array) -> Array:
    """Smallest distance to any present obstacle over all steps: -> (...,); +inf when none is present."""
    return amin(where(mask, distances(position, obstacles), float("inf")), (-2, -1))
