"""Flow-matching navigation planners: `cfm` (guided Euler ODE, the cheapest of 64) and `cfm-mppi`.

The paper's CFM baseline on UCY (imle_gmpc.tex V-B and the appendix planning table: Euler over the tau schedule
[0.0, 0.5, 0.8, 0.85, 0.9, 0.92, 0.94, 0.96, 0.98, 1.0], 9 steps, "the same guidance function with 10 guidance
iterations per sampling step"; CFM-MPPI by Mizuta & Leung, docs/sources.md, "CFM-MPPI"). The velocity field is the
flow family's U-Net FiLM-conditioned on the IMLE navigation condition vector; it generates single-integrator
controls. After every Euler step x <- x + (tau_{i+1} - tau_i) v(x, tau_i, c) the sample takes CoBL's CBF/CLF
guidance steps (imlectl/planners/cobl.py, `GuidedNavSampling.guide`). `cfm-mppi` hands the guided samples to
MPPI as `imle-mppi` does with IMLE's (imlectl/planners/imle_nav.py); selection uses imlectl.control.nav_cost.

Name: `cfm` is the flow family's planner on either domain: for a navigation checkpoint this one, for a Maze2D
one the inpainting planner (imlectl/planners/cfm.py); `cfm-nav`, its older name here, is an alias
(imlectl/families.py), and artifacts it wrote under that name read as `cfm`. Deviations: CFM-MPPI injects the
reward gradient into the velocity (x moves by dt * scale * grad within the Euler step) and runs a transformer;
here the guidance moves x between Euler steps by CoBL's normalised-gradient rule, and the network is the U-Net
shared with IMLE and CoBL.
"""

from __future__ import annotations

from typing import Any

from torch import nn

from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.samplers import build_flow_sampler
from imlectl.planners.cobl import GuidedNavSampling
from imlectl.planners.imle_nav import IMLEMPPIPlanner, NavIMLEPlanner


class _EulerSampling(GuidedNavSampling):
    """The flow checkpoint's Euler sampler over its tau schedule."""

    def __init__(self, model: nn.Module, info: CheckpointInfo, num_candidates: int, *args: Any, **kwargs: Any):
        super().__init__(model, info, num_candidates, *args, **kwargs)
        self.sampler = build_flow_sampler(info.run.flow)


class CFMNavPlanner(_EulerSampling, NavIMLEPlanner):
    """CFM: guided Euler integration over K = 64 samples; the lowest navigation cost one is chosen."""

    name = "cfm"


class CFMMPPIPlanner(_EulerSampling, IMLEMPPIPlanner):
    """CFM's guided samples as MPPI proposals, each refined over its own perturbations, as `imle-mppi`."""

    name = "cfm-mppi"
