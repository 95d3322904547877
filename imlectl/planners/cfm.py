"""The CFM planner: K trajectories integrated by Euler steps of a learned velocity field, with start/goal inpainting.

The paper's flow-matching baseline (imle_gmpc.tex section V, appendix planning table; Mizuta & Leung 2025):
x starts as Gaussian noise at tau = 0 and follows x <- x + (tau_{i+1} - tau_i) v(x, tau_i) over the tau schedule
[0.0, 0.5, 0.8, 0.85, 0.9, 0.92, 0.94, 0.96, 0.98, 1.0] (9 Euler steps) to tau = 1. On Maze2D the start and goal
are written into the first and last observation before and after every step, as the Diffuser planner does.

Guidance is the Diffuser planner's hook (`imlectl.planners.diffuser.SamplingPlanner.follow_guide`): between the
velocity call and the Euler step, `guide_steps` gradient steps on the guide's cost, timed as `refine_ms`.
Selection is the IMLE planner's: nearest to start + goal, plus the guide's cost when a guide is given.
Deviations: the paper's CFM injects reward gradients into the velocity (x moves by dt * scale * grad);
here the step moves x by scale * grad directly, the same hook for every sampler.
"""

from __future__ import annotations

from torch import nn

from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.samplers import FlowEulerSampler, build_flow_sampler
from imlectl.planners.diffuser import Guide, SamplingPlanner


class CFMPlanner(SamplingPlanner):
    """Flow matching on Maze2D: Euler ODE over the tau schedule with start/goal inpainting, K candidates at once."""

    name = "cfm"

    def __init__(
        self,
        model: nn.Module,
        info: CheckpointInfo,
        num_candidates: int,
        *,
        sampler: FlowEulerSampler | None = None,
        guide: Guide | None = None,
        guide_scale: float = 0.1,
        guide_steps: int = 1,
    ):
        config = info.run.flow
        super().__init__(
            model,
            info,
            num_candidates,
            sampler=sampler if sampler is not None else build_flow_sampler(config),
            inpaint=config.inpaint,
            guide=guide,
            guide_scale=guide_scale,
            guide_steps=guide_steps,
        )
