"""CoBL navigation planners: `cobl` (guided DDIM, the cheapest of 64) and `cobl-mppi` (its samples inside MPPI).

Follows CoBL-Diffusion (Mizuta & Leung, IROS 2024) as the paper uses it (imle_gmpc.tex V-B and the appendix
planning table: DDIM with 50 sampling steps, 10 guidance iterations per step; docs/sources.md, "CoBL-Diffusion"). The
denoiser is the diffusion family's U-Net FiLM-conditioned on the IMLE navigation condition vector
(imlectl/models/nav_condition.py) and generates ego-centric single-integrator controls u; positions follow by
p = p_0 + cumsum(dt u). After every DDIM step the sample takes `GuidanceConfig.iterations` steps

    x <- x + s_cbf grad R_cbf / ||grad R_cbf|| + s_clf grad R_clf / ||grad R_clf||

with the CBF reward R_cbf = sum_t of the negative parts of c_t = 2 (p_t - p_o,t).(u_t - u_o) + a h_t, the k worst
pedestrians of each step weighted k..1 (imlectl.control.cbf), and the CLF reward R_clf = sum_t of the negative
parts of -(2 (p_t - g).u_t + 0.5 V_t) (imlectl.control.clf); pedestrians are constant-velocity obstacles from
their last observed state, at the safety radius chosen at inference. Gradients are taken with respect to the
normalised sample x and normalised per sample over its whole (H, 2) control sequence.

Selection and MPPI are the IMLE planners' (imlectl/planners/imle_nav.py): `cobl` keeps the lowest
`imlectl.control.nav_cost` of its samples, `cobl-mppi` refines each sample by MPPI over its own 32 perturbations
exactly as `imle-mppi` refines IMLE's proposals. Timings: generate = the network calls and sampler steps,
refine = guidance (plus MPPI), select = costing and choosing.

Deviations (ours; CoBL's code is not in reach here): the guidance scales (`GuidanceConfig`), k = 3 worst
pedestrians, the pairing of p_t = p_0 + dt sum_{s<=t} u_s with u_t and the pedestrians' positions at t = 1..H,
100 cosine training steps with x0 prediction, and one shared U-Net with IMLE in place of CoBL's own.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any

import torch
from torch import nn

from imlectl.control.cbf import cbf_penalty, cbf_residual, constant_velocity_prediction
from imlectl.control.clf import CLF_RATE, clf_penalty, clf_residual
from imlectl.control.nav_cost import NavScene, remaining_steps
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.samplers import Sampler, build_diffusion_sampler, sampler_step, sampling_timesteps
from imlectl.planners.generator import Sampled
from imlectl.planners.imle_nav import IMLEMPPIPlanner, NavIMLEPlanner
from imlectl.planners.nav_base import NavPlanContext
from imlectl.planners.nav_tensors import cost_scene


@dataclass(frozen=True)
class GuidanceConfig:
    """CoBL's CBF/CLF reward guidance, applied after every sampler step."""

    iterations: int = 10  # guidance steps per sampling step (paper appendix; CoBL)
    cbf_scale: float = 0.05  # s_cbf, length of the CBF step in normalised units (ours)
    clf_scale: float = 0.01  # s_clf, length of the CLF step in normalised units (ours)
    worst_k: int = 3  # pedestrians counted per step, weighted k..1 (ours: CoBL's k is not given)
    cbf_alpha: float = 1.0  # a of the CBF condition (CoBL)
    clf_rate: float = CLF_RATE  # l of the CLF condition (CoBL: 0.5)

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.cbf_scale < 0 or self.clf_scale < 0 or self.worst_k <= 0:
            raise ConfigError(f"guidance needs iterations, scales >= 0 and worst_k > 0, got {self}")


def guidance_costs(
    controls: torch.Tensor, scene: NavScene, config: GuidanceConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """CoBL's CBF and CLF costs (minus the rewards, >= 0) of world controls (B, K, H, 2) -> two (B, K); with
    `scene.steps` set (the replan protocol), of its first `steps` steps only."""
    controls, scene = remaining_steps(controls, scene)
    steps = controls.shape[-2]
    positions = scene.position[:, None, None] + scene.dt_s * controls.cumsum(-2)  # p_1..p_H (B, K, H, 2)
    obstacles = constant_velocity_prediction(scene.obstacles, scene.obstacle_velocities, steps, scene.dt_s)
    obstacle_u = scene.obstacle_velocities[:, :, None].expand_as(obstacles)  # (B, M, H, 2)
    residual = cbf_residual(
        positions, controls, obstacles[:, None], obstacle_u[:, None], scene.radius_m, config.cbf_alpha
    )  # (B, K, M, H)
    mask = scene.obstacle_mask[:, None, :, None].expand_as(residual)
    cbf = -cbf_penalty(residual, mask, config.worst_k)
    clf = -clf_penalty(clf_residual(positions, controls, scene.goal[:, None], config.clf_rate))
    return cbf, clf


def _unit(grad: torch.Tensor) -> torch.Tensor:
    """Each sample's gradient (N, H, D) divided by its norm (zero stays zero)."""
    norm = grad.flatten(1).norm(dim=1).clamp_min(1e-12)
    return grad / norm[:, None, None]


def _detached_scene(scene: NavScene) -> NavScene:
    """The scene's tensors as ordinary (non-inference) tensors, usable inside autograd."""
    tensors = {f.name: getattr(scene, f.name) for f in fields(scene) if f.init}
    return replace(scene, **{k: v.clone() for k, v in tensors.items() if isinstance(v, torch.Tensor)})


class GuidedNavSampling:
    """An iterative sampler with CoBL guidance as the `sample` hook of a navigation planner.

    Mixed in before `NavIMLEPlanner` or `IMLEMPPIPlanner`, whose condition, scoring and MPPI (the core's other
    hooks, imlectl/planners/generator.py) it keeps; subclasses set `self.sampler` (the diffusion or flow
    sampler of the checkpoint).
    """

    model: nn.Module
    info: CheckpointInfo
    num_candidates: int
    horizon: int
    sampler: Sampler  # set by the subclass: the checkpoint family's sampler
    condition: Callable[[NavPlanContext], torch.Tensor]  # NavIMLEPlanner.condition

    def __init__(
        self,
        model: nn.Module,
        info: CheckpointInfo,
        num_candidates: int,
        *args: Any,
        guidance: GuidanceConfig | None = None,
        **kwargs: Any,
    ):
        # the sampler loop calls the eager network itself; the IMLE base's network forward is not used
        super().__init__(model, info, num_candidates, *args, graph="eager", **kwargs)  # type: ignore[call-arg]
        self.guidance = guidance or GuidanceConfig()

    def guide(self, x: torch.Tensor, scene: NavScene) -> torch.Tensor:
        """`guidance.iterations` CBF/CLF steps from normalised samples x (B K, H, 2); a new tensor."""
        config = self.guidance
        batch = scene.position.shape[0]
        with torch.inference_mode(False), torch.enable_grad():
            x = x.clone()
            scene = _detached_scene(scene)
            for _ in range(config.iterations):
                point = x.detach().requires_grad_(True)
                controls = self.info.normalizer.unnormalize(point).view(batch, -1, *point.shape[1:])
                cbf, clf = guidance_costs(controls, scene, config)
                step = torch.zeros_like(x)
                for cost, scale in ((cbf, config.cbf_scale), (clf, config.clf_scale)):
                    if scale > 0 and cost.requires_grad:
                        (grad,) = torch.autograd.grad(cost.sum(), point, retain_graph=True)
                        step = step - scale * _unit(grad)  # descend the cost = ascend CoBL's reward
                x = x.detach() + step
        return x

    def sample(self, ctx: NavPlanContext, generator: torch.Generator | None) -> Sampled:
        """World-frame candidate controls (B, K, H, 2), float32, and the time spent guiding them."""
        weight = next(self.model.parameters())
        cond = self.condition(ctx).repeat_interleave(self.num_candidates, dim=0).to(weight.dtype)
        scene = cost_scene(ctx)
        x = torch.randn((cond.shape[0], self.horizon, 2), generator=generator)
        guide_s = 0.0
        for index, t in enumerate(sampling_timesteps(self.sampler)):
            output = self.model(x.to(weight.dtype), t, cond).float()
            x = sampler_step(self.sampler, output, index, t, x, generator)
            if self.guidance.iterations:
                begin = time.perf_counter()
                x = self.guide(x, scene)
                guide_s += time.perf_counter() - begin
        controls = self.info.normalizer.unnormalize(x.float())
        return Sampled(controls.view(ctx.observation.shape[0], self.num_candidates, self.horizon, 2), guide_s * 1e3)


class _DDIMSampling(GuidedNavSampling):
    """The diffusion checkpoint's sampler (DDIM, 50 steps in the cobl-nav-h20 preset)."""

    def __init__(self, model: nn.Module, info: CheckpointInfo, num_candidates: int, *args: Any, **kwargs: Any):
        super().__init__(model, info, num_candidates, *args, **kwargs)
        self.sampler = build_diffusion_sampler(info.run.diffusion)


class CoBLPlanner(_DDIMSampling, NavIMLEPlanner):
    """CoBL: guided DDIM over K = 64 samples; the lowest navigation cost one is chosen."""

    name = "cobl"


class CoBLMPPIPlanner(_DDIMSampling, IMLEMPPIPlanner):
    """CoBL's guided samples as MPPI proposals, each refined over its own perturbations, as `imle-mppi`."""

    name = "cobl-mppi"
