"""The `straight` navigation planner: a constant-speed line from the robot to the goal.

The baseline of the paper's navigation tables ("Line" / "Straight", imle_gmpc.tex Table V and the appendix
H 40 / H 80 tables): the speed is chosen so that the robot arrives at the goal after the full horizon
(H dt seconds). Pedestrians are ignored; the shared cost is still reported for the one candidate.
"""

from __future__ import annotations

import time

import torch

from imlectl.control.nav_cost import NavCostConfig, nav_cost
from imlectl.planners.base import Plan, PlanTimings
from imlectl.planners.nav_base import NavigationPlanner, NavPlanContext, straight_controls
from imlectl.planners.nav_tensors import cost_scene, nav_trajectories


class StraightPlanner(NavigationPlanner):
    """One candidate: the straight line to the goal at constant speed."""

    name = "straight"

    def __init__(self, cost: NavCostConfig | None = None, num_candidates: int | None = None):
        self.cost = cost or NavCostConfig()
        self.num_candidates = 1  # a single line, whatever `num_candidates` asks

    @torch.inference_mode()
    def plan(self, ctx: NavPlanContext, *, generator: torch.Generator | None = None) -> Plan:
        start = time.perf_counter()
        controls = torch.from_numpy(straight_controls(ctx))[:, None]  # (B, 1, H, 2)
        scene = cost_scene(ctx)
        trajectory = nav_trajectories(scene.position, controls, ctx.dt_s)
        generated = time.perf_counter()
        costs = nav_cost(controls, scene, self.cost)
        done = time.perf_counter()
        timings = PlanTimings((generated - start) * 1e3, 0.0, (done - generated) * 1e3)
        return Plan(trajectory[:, 0].numpy(), trajectory.numpy(), costs.numpy(), timings)
