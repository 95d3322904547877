"""The shared navigation planning cost, on torch tensors with K candidates batched.

Paper (imle_gmpc.tex IV-D, V-B): a CBF safety penalty with the safety radius set at inference, a CLF
goal-progress term, and a temporally discounted penalty on deviation from the previous plan; pedestrians are
constant-velocity obstacles from their last observed state. Terms and their sources (docs/sources.md,
"CoBL-Diffusion" and "CFM-MPPI"):

- `cbf`: CoBL-Diffusion (Mizuta & Leung 2024): residual c_t = 2 (p_t - p_o,t).(u_t - u_o) + a h_t with
  h = ||p - p_o||^2 - r^2, a = 1; the cost is minus the sum of its negative parts (imlectl.control.cbf).
- `clf`: CoBL: c_t = -(2 (p_t - g).u_t + 0.5 V_t), V = ||p - g||^2; minus the sum of its negative parts.
- `clearance`: CFM-MPPI (Mizuta & Leung): sum_t (1 + 0.99^t) sum_o min(exp(-20 (d - r)), 1), weight 100.
- `goal`: CFM-MPPI: 0.1 (sum_t ||p_t - g|| + ||p_T - g||) (stage plus terminal distance).
- `control_change`: CFM-MPPI: 0.1 sum_t ||u_t - u_{t-1}|| (u_{-1} the current velocity).
- `previous`: the paper's temporally discounted deviation from the previous plan, with CFM-MPPI's weight 0.1:
  sum_t gamma^t ||u_t - U_prev[t]||^2, U_prev the previous plan shifted to now.

Deviation: the paper gives the three terms but no weights. We add CFM-MPPI's clearance, goal-distance and
control-change terms (its weights), because the CBF residual alone barely separates a grazing pass from a
collision, and keep CoBL's CBF and CLF residuals with weights of our choosing (`NavCostConfig`,
imlectl/control/nav_cost_config.py, which imports no torch).
Shapes: B problems, K candidates, T steps, M obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch

from imlectl.control.clf import clf_penalty, clf_residual
from imlectl.control.nav_cost_config import NavCostConfig
from imlectl.errors import ConfigError


@dataclass(frozen=True)
class NavScene:
    """What the cost knows about B planning problems, as float32 tensors (world metres)."""

    position: torch.Tensor  # (B, 2) robot's current position p_0
    velocity: torch.Tensor  # (B, 2) robot's current velocity
    goal: torch.Tensor  # (B, 2)
    obstacles: torch.Tensor  # (B, M, 2) pedestrians' last observed positions
    obstacle_velocities: torch.Tensor  # (B, M, 2) their last observed velocities
    obstacle_mask: torch.Tensor  # (B, M) bool, the slot holds a pedestrian
    radius_m: float  # safety radius r, set at inference
    dt_s: float  # seconds per step
    previous: torch.Tensor | None = None  # (B, T, 2) the previous plan's controls shifted to now, or None
    # steps that count (the replan protocol: the steps left to the fixed end, the goal at the last of them);
    # None: all T. Later steps are padding that the cost ignores.
    steps: int | None = None
    # every slot holds a pedestrian, so the cost needs no mask; set here, outside any compiled cost graph
    dense: bool = field(init=False)

    def __post_init__(self) -> None:
        if not self.radius_m > 0:
            raise ConfigError(f"`cost.radius` must be > 0, got {self.radius_m}")
        object.__setattr__(self, "dense", bool(self.obstacle_mask.all()))


def padded_obstacles(scene: NavScene, minimum: int) -> NavScene:
    """The scene with empty (masked) obstacle slots added until it has at least `minimum`; costs are unchanged."""
    missing = minimum - scene.obstacles.shape[1]
    if missing <= 0:
        return scene

    def pad(slots: torch.Tensor, value: float | bool) -> torch.Tensor:  # (B, M, ...) -> (B, minimum, ...)
        return torch.cat([slots, slots.new_full((slots.shape[0], missing, *slots.shape[2:]), value)], dim=1)

    return replace(
        scene,
        obstacles=pad(scene.obstacles, 0.0),
        obstacle_velocities=pad(scene.obstacle_velocities, 0.0),
        obstacle_mask=pad(scene.obstacle_mask, False),
    )


def remaining_steps(controls: torch.Tensor, scene: NavScene) -> tuple[torch.Tensor, NavScene]:
    """The first `scene.steps` steps of `controls` (..., T, 2) and of the previous plan, with a scene that counts
    every step it is given: the cost of the steps left to the goal."""
    if scene.steps is None:
        return controls, scene
    previous = None if scene.previous is None else scene.previous[:, : scene.steps]
    return controls[..., : scene.steps, :], replace(scene, previous=previous, steps=None)


def rollout(position: torch.Tensor, controls: torch.Tensor, dt: float) -> torch.Tensor:
    """Single integrator p_t = p_0 + dt sum_{s<t} u_s: (..., 2), (..., T, 2) -> p_1..p_T (..., T, 2)."""
    return position[..., None, :] + dt * controls.cumsum(-2)


def obstacle_paths(scene: NavScene, steps: int) -> torch.Tensor:
    """Constant-velocity obstacle positions at t = 0..steps-1: (B, M, steps, 2)."""
    t = torch.arange(steps, dtype=scene.obstacles.dtype, device=scene.obstacles.device) * scene.dt_s
    return scene.obstacles[:, :, None] + t[:, None] * scene.obstacle_velocities[:, :, None]


def nav_cost_terms(controls: torch.Tensor, scene: NavScene, config: NavCostConfig) -> dict[str, torch.Tensor]:
    """Each weighted cost term of candidates `controls` (B, K, T, 2) -> {name: (B, K)}.

    The CBF residual is computed here from one shared robot-obstacle difference tensor (the same formula as
    imlectl.control.cbf.cbf_residual, which tests compare against): the cost runs on 2,048 samples per plan.
    With `scene.steps` set, only the first `steps` steps count and the terminal goal distance is at p_steps.
    """
    controls, scene = remaining_steps(controls, scene)
    batch, count, steps, _ = controls.shape
    dt = scene.dt_s
    p0 = scene.position[:, None, None]  # (B, 1, 1, 2)
    path = torch.cat([p0.expand(batch, count, 1, 2), p0 + dt * controls.cumsum(-2)], dim=2)  # p_0..p_T

    # obstacles at t = 0..T (constant velocity); residuals pair p_t with u_t at t = 0..T-1. x and y are kept
    # apart: elementwise arithmetic on (B, K, M, T) is much faster on a CPU than reductions over a size-2 dim.
    obstacles = obstacle_paths(scene, steps + 1)[:, None]  # (B, 1, M, T+1, 2)
    dx = path[:, :, None, :, 0] - obstacles[..., 0]  # (B, K, M, T+1)
    dy = path[:, :, None, :, 1] - obstacles[..., 1]
    squared = torch.addcmul(dx * dx, dy, dy)
    # cost_scene drops slots empty in every problem, so for one problem (the planners' case) all are present
    mask = None if scene.dense else scene.obstacle_mask[:, None, :, None]  # (B, 1, M, 1)
    obstacle_u = scene.obstacle_velocities[:, None, :, None]  # (B, 1, M, 1, 2)
    rel_ux = controls[:, :, None, :, 0] - obstacle_u[..., 0]  # (B, K, M, T)
    rel_uy = controls[:, :, None, :, 1] - obstacle_u[..., 1]
    dot = torch.addcmul(dx[..., :-1] * rel_ux, dy[..., :-1], rel_uy)  # (p - p_o) . (u - u_o)
    h = squared[..., :-1] - scene.radius_m**2
    residual = torch.add(h if config.cbf_alpha == 1.0 else config.cbf_alpha * h, dot, alpha=2.0).clamp_(max=0.0)
    cbf = -(residual if mask is None else torch.where(mask, residual, 0.0)).sum((-2, -1))

    gap = squared[..., 1:].clamp_min(1e-12).sqrt_()  # distances at t = 1..T
    t = torch.arange(1, steps + 1, dtype=controls.dtype, device=controls.device)
    # min(exp(-s (d - r)), 1) = exp(min(-s (d - r), 0)); the floor at -30 keeps exp out of slow denormals
    sharp = config.clearance_sharpness
    bump = gap.mul_(-sharp).add_(sharp * scene.radius_m).clamp_(-30.0, 0.0).exp_()
    if mask is not None:
        bump = torch.where(mask, bump, 0.0)
    clearance = (bump.sum(-2) * (1.0 + 0.99**t)).sum(-1)

    goal = scene.goal[:, None]  # (B, 1, 2)
    clf = -clf_penalty(clf_residual(path[:, :, :-1], controls, goal, config.clf_rate))
    to_goal = path[:, :, 1:] - goal[:, :, None]
    distance = (to_goal[..., 0].square() + to_goal[..., 1].square()).sqrt()
    goal_term = distance.sum(-1) + distance[..., -1]

    previous_u = torch.cat([scene.velocity[:, None, None].expand(batch, count, 1, 2), controls[:, :, :-1]], dim=2)
    step = controls - previous_u
    change = (step[..., 0].square() + step[..., 1].square()).clamp_min(1e-12).sqrt().sum(-1)

    terms = {
        "cbf": config.cbf_weight * cbf,
        "clf": config.clf_weight * clf,
        "clearance": config.clearance_weight * clearance,
        "goal": config.goal_weight * goal_term,
        "control_change": config.control_change_weight * change,
    }
    if scene.previous is not None:
        discount = config.previous_discount ** torch.arange(steps, dtype=controls.dtype, device=controls.device)
        off = controls - scene.previous[:, None]
        deviation = off[..., 0].square() + off[..., 1].square()
        terms["previous"] = config.previous_weight * (discount * deviation).sum(-1)
    return terms


def nav_cost(controls: torch.Tensor, scene: NavScene, config: NavCostConfig) -> torch.Tensor:
    """Total cost of candidates `controls` (B, K, T, 2) -> (B, K); lower is better."""
    return torch.stack(list(nav_cost_terms(controls, scene, config).values())).sum(0)
