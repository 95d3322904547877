"""The torch side of the navigation plan layout (imlectl/planners/nav_base.py): a context as the cost's float32
`NavScene`, and controls rolled out into plan rows [p_{t+1}, u_t].

Apart from nav_base so that the context, the planner base class and the server (imlectl/serve/) import no torch:
the ONNX Runtime navigation planner (imlectl/planners/onnx_nav.py) runs without it.
"""

from __future__ import annotations

import numpy as np
import torch

from imlectl.control.nav_cost import NavScene
from imlectl.planners.nav_base import NavPlanContext, shifted_controls


def cost_scene(ctx: NavPlanContext) -> NavScene:
    """The cost's view of a context (float32 tensors): pedestrian slots empty in every problem dropped, the
    previous plan shifted to now when there is one."""
    obs = torch.as_tensor(ctx.observation, dtype=torch.float32)
    present = np.asarray(ctx.neighbour_mask, bool)
    keep = present.any(0)  # slots empty in every problem cost time and add nothing
    neighbours = torch.as_tensor(np.asarray(ctx.neighbours)[:, keep], dtype=torch.float32)
    previous = None
    if ctx.previous is not None:
        previous = torch.as_tensor(
            shifted_controls(ctx.previous, ctx.previous_shift_s, ctx.dt_s, ctx.horizon), dtype=torch.float32
        )
    return NavScene(
        position=obs[:, :2],
        velocity=obs[:, 2:4],
        goal=torch.as_tensor(ctx.goal, dtype=torch.float32)[:, :2],
        obstacles=neighbours[..., :2],
        obstacle_velocities=neighbours[..., 2:4],
        obstacle_mask=torch.as_tensor(present[:, keep]),
        radius_m=ctx.radius_m,
        dt_s=ctx.dt_s,
        previous=previous,
        steps=ctx.steps_left,
    )


def nav_trajectories(position: torch.Tensor, controls: torch.Tensor, dt: float) -> torch.Tensor:
    """[p_{t+1}, u_t] rows from p_0 (B, 2) and controls (B, ..., H, 2) -> (B, ..., H, 4)."""
    p0 = position.view(position.shape[0], *([1] * (controls.dim() - 3)), 2)
    positions = p0[..., None, :] + dt * controls.cumsum(-2)
    return torch.cat([positions, controls], dim=-1)
