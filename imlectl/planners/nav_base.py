"""What the navigation planners (straight, mppi, imle, imle-mppi) share: their context and plan layout.

A navigation plan's trajectory is (B, H, 4): rows [x_{t+1}, y_{t+1}, u_x,t, u_y,t] for t = 0..H-1, world
metres and metres per second, with single-integrator controls u and p_{t+1} = p_t + dt u_t (CoBL's robot,
docs/sources.md, "CoBL-Diffusion"). `NavPlanContext` extends `PlanContext` with the pedestrians' last observed states,
the safety radius chosen at inference, and the time grid; the warm start travels in `previous`.
This module imports no torch (the server and the ONNX Runtime planner run without it); the torch side of the
layout, the cost's scene of a context and the rollout into plan rows, is imlectl/planners/nav_tensors.py.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from imlectl.control.nav_cost_config import NavCostConfig
from imlectl.errors import ConfigError
from imlectl.planners.base import Plan, PlanContext
from imlectl.planners.mppi_config import MPPIConfig

if TYPE_CHECKING:
    import torch

NAV_TRAJECTORY_DIM = 4  # x, y, u_x, u_y
MAX_SPEED_MPS = 2.5  # control bound of sampled plans (pedestrian speeds in ETH/UCY stay below ~2 m/s; ours)


@dataclass(frozen=True)
class NavPlanContext(PlanContext):
    """PlanContext for navigation. observation (B, 4) robot x, y, vx, vy; goal (B, 2)."""

    neighbours: np.ndarray | None = None  # (B, M, 4) pedestrians' last observed x, y, vx, vy
    neighbour_mask: np.ndarray | None = None  # (B, M) bool
    ego_history: np.ndarray | None = None  # (B, P+1, 4) the robot's past states ending at the current one
    radius_m: float = 0.5  # safety radius of the cost
    horizon: int = 20  # H steps to plan
    dt_s: float = 0.4  # seconds per step
    previous_shift_s: float = 0.0  # seconds since `previous` was planned (its controls are shifted by this)
    # steps left to the fixed end (the replan protocol): the goal is due at step `steps_left`, later steps of
    # the H planned are padding that the cost ignores; None: the goal is due at step H
    steps_left: int | None = None

    def __post_init__(self) -> None:
        if self.goal is None or self.neighbours is None or self.neighbour_mask is None:
            raise ValueError("a navigation context needs goal, neighbours and neighbour_mask")
        if not self.radius_m > 0:
            raise ConfigError(f"`cost.radius` must be > 0, got {self.radius_m}")
        if self.steps_left is not None and not 0 < self.steps_left <= self.horizon:
            raise ConfigError(f"steps left must be in 1..{self.horizon} (the horizon), got {self.steps_left}")

    @property
    def goal_step(self) -> int:
        """The step at which the goal is due: steps_left, or the horizon."""
        return self.horizon if self.steps_left is None else self.steps_left


class NavigationPlanner(ABC):
    """Base of the planners that plan `NavPlanContext` problems: what the navigation evaluation asks of them.

    Subclasses set `name`, `num_candidates` and `cost` at construction (imlectl/planners/registry.py builds
    them complete), and override the class defaults where they apply.
    """

    name: str
    num_candidates: int  # K trajectory samples per plan (`--candidates`)
    cost: NavCostConfig  # the shared planning cost (imlectl/control/nav_cost.py)
    horizon: int | None = None  # the time grid a checkpoint was trained for (None: any grid)
    dt_s: float | None = None
    compiled: bool = False  # compiled graphs: the evaluation plans through each one before timing
    mppi: MPPIConfig | None = None  # MPPI's settings, where the planner refines with MPPI
    quantization: dict[str, Any] | None = None  # an int8 generator's record (imlectl/planners/int8.py); None: float

    def reset(self) -> None:  # noqa: B027 (a default, not abstract: most planners keep no state)
        """Stateless by default: the warm start comes in the context."""

    @property
    def proposal_rule(self) -> str | None:
        """How MPPI refines a generator's proposals (`mppi.proposals`); None where there are none to refine."""
        return None

    def check_context(self, ctx: NavPlanContext) -> None:
        """ConfigError when the context's time grid is not the one the checkpoint was trained for (if any)."""
        if self.horizon is None or self.dt_s is None:
            return
        if ctx.horizon != self.horizon or abs(ctx.dt_s - self.dt_s) > 1e-9:
            raise ConfigError(
                f"the checkpoint was trained for H {self.horizon} at dt {self.dt_s:g} s; the scenes have "
                f"H {ctx.horizon} at dt {ctx.dt_s:g} s"
            )

    def random_source(self, seed: int) -> Any:
        """A seeded source of the randomness its plans draw (`plan(generator=)`): a torch.Generator; the ONNX
        Runtime planner's is a numpy Generator (imlectl/planners/onnx_nav.py)."""
        import torch

        return torch.Generator().manual_seed(seed)

    @abstractmethod
    def plan(self, ctx: NavPlanContext, *, generator: torch.Generator | np.random.Generator | None = None) -> Plan:
        """The plan for ctx's problems (B of them), drawing its randomness from `generator`."""


def shifted_controls(previous: Plan, shift_s: float, dt: float, horizon: int) -> np.ndarray:
    """The previous plan's controls from `shift_s` seconds on, piecewise constant, last one held: (B, H, 2)."""
    controls = previous.trajectory[..., 2:4]
    offset = int(np.floor(shift_s / dt + 1e-9))
    index = np.minimum(np.arange(horizon) + offset, controls.shape[1] - 1)
    return controls[:, index]


def straight_controls(ctx: NavPlanContext) -> np.ndarray:
    """Constant-velocity line from the robot to the goal, arriving at step `ctx.goal_step` and resting there
    for the rest of the H steps: (B, H, 2)."""
    velocity = (np.asarray(ctx.goal)[:, :2] - ctx.observation[:, :2]) / (ctx.goal_step * ctx.dt_s)
    moving = (np.arange(ctx.horizon) < ctx.goal_step)[None, :, None]
    return np.where(moving, velocity[:, None], 0.0).astype(np.float32)
