"""The Diffuser planner: K trajectories denoised in one batch with start/goal inpainting, the cheapest one chosen.

Follows Diffuser's Maze2D planning (janner2022diffuser, `scripts/plan_maze2d.py`,
`diffuser/models/diffusion.py::p_sample_loop`): start from Gaussian noise, write the start and goal into the
first and last observation, then for every sampling step call the denoiser, take the sampler's step and write
them in again. DDPM over all training steps is Diffuser's setting; DDIM with n steps is
`--set diffusion.sampler=ddim --set diffusion.sample_steps=n` at training time, or `sampler=` here.

Guidance (STYLE.md item 3): an optional `guide` maps normalised trajectories (N, H, D) to costs (N,); between
the model call and the sampler's step, `guide_steps` gradient steps `x <- x - guide_scale * grad_x sum(cost)`
are taken on the current sample, and the time they take is reported as `refine_ms`. Diffuser's value guidance
ascends a learned value the same way, with the sign flipped.

The sampler and the guide work in float32; the network in its weights' dtype (`imlectl eval --dtype bf16`).

Selection, as the IMLE planner: the cost of a candidate is how far its first and last observations are from
the start and the goal (raw units), plus the guide's cost of the final sample when a guide is given.
Deviations: Diffuser plans one trajectory (batch 1); here K candidates share each network call.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.diffusion import endpoint_inpainting
from imlectl.models.samplers import (
    DDIMSampler,
    DDPMSampler,
    Sampler,
    build_diffusion_sampler,
    sampler_step,
    sampling_timesteps,
)
from imlectl.planners.base import PlanContext
from imlectl.planners.generator import GeneratorPlanner, Sampled
from imlectl.planners.imle import endpoint_costs

Guide = Callable[[torch.Tensor], torch.Tensor]  # normalised trajectories (N, H, D) -> costs (N,)


class _Denoised(NamedTuple):
    """A sampling planner's candidates: in raw units for the plan, normalised for the guide's cost."""

    candidates: np.ndarray  # (B, K, H, D) raw
    x: torch.Tensor  # (B K, H, D) normalised


class SamplingPlanner(GeneratorPlanner[PlanContext]):
    """Shared loop of the iterative (diffusion, flow) planners around a sampler with its timesteps set: the
    core's `sample` hook (imlectl/planners/generator.py); the condition and the score are the IMLE planner's
    (start, goal) and endpoint cost, plus the guide's cost."""

    name = "sampling"
    grad_mode = torch.no_grad  # the guide takes gradients

    def __init__(
        self,
        model: nn.Module,
        info: CheckpointInfo,
        num_candidates: int,
        *,
        sampler: Sampler,
        inpaint: bool,
        guide: Guide | None = None,
        guide_scale: float = 0.1,
        guide_steps: int = 1,
    ):
        if sampler.timesteps is None:
            raise ValueError("call sampler.set_timesteps() before handing it to the planner")
        if guide_steps < 0 or guide_scale < 0:
            raise ValueError(f"guide_steps and guide_scale must be >= 0, got {guide_steps} and {guide_scale}")
        super().__init__(model, info, num_candidates)
        self.sampler = sampler
        self.inpaint = inpaint
        self.guide = guide
        self.guide_scale = guide_scale
        self.guide_steps = guide_steps
        self._obs_norm = info.normalizer.sliced(0, info.observation_dim)
        self._normalizer = info.normalizer

    def follow_guide(self, x: torch.Tensor) -> torch.Tensor:
        """`guide_steps` gradient steps down the guide's cost from x (N, H, D); x itself is left as it is."""
        if self.guide is None:
            return x
        for _ in range(self.guide_steps):
            with torch.enable_grad():
                point = x.detach().requires_grad_(True)
                (grad,) = torch.autograd.grad(self.guide(point).sum(), point)
            x = x - self.guide_scale * grad
        return x

    def condition(self, ctx: PlanContext) -> torch.Tensor:
        """(start, goal), normalised, on the network's device: (B, 2 O)."""
        if ctx.goal is None:
            raise ValueError(f"the {self.name} Maze2D planner needs a goal")
        device = next(self.model.parameters()).device
        start = torch.from_numpy(self._obs_norm.normalize(ctx.observation)).to(device)
        goal = torch.from_numpy(self._obs_norm.normalize(ctx.goal)).to(device)
        return torch.cat([start, goal], dim=1)

    def sample(self, ctx: PlanContext, generator: torch.Generator | None) -> Sampled:
        """K samples per problem from noise through the sampler's steps, start and goal inpainted (where the
        family does), the guide followed between the network call and the step (timed as refine)."""
        weight = next(self.model.parameters())
        device, dtype = weight.device, weight.dtype  # the sampler runs in float32, the network in its own dtype
        k, horizon, dim = self.num_candidates, self.info.run.task.horizon, self.info.transition_dim
        pair = self.condition(ctx)
        start, goal = pair.split(self.info.observation_dim, dim=1)
        cond = pair.repeat_interleave(k, dim=0)  # (B K, 2 O)
        known = endpoint_inpainting(start.repeat_interleave(k, 0), goal.repeat_interleave(k, 0), horizon, dim)
        apply = known.apply if self.inpaint else (lambda x: x)
        x = apply(torch.randn((cond.shape[0], horizon, dim), generator=generator, device=device))
        guide_s = 0.0
        for index, t in enumerate(sampling_timesteps(self.sampler)):
            output = self.model(x.to(dtype), t, cond.to(dtype)).float()
            if self.guide is not None:
                guided = time.perf_counter()
                x = self.follow_guide(x)
                guide_s += time.perf_counter() - guided
            x = apply(sampler_step(self.sampler, output, index, t, x, generator))
        batch = ctx.observation.shape[0]
        candidates = self._normalizer.unnormalize(x.float().cpu()).view(batch, k, horizon, dim).numpy()
        return Sampled(_Denoised(candidates, x), guide_s * 1e3)

    def score(self, candidates: _Denoised, ctx: PlanContext) -> np.ndarray:
        """The IMLE planner's endpoint cost, plus the guide's cost of the final sample when a guide is given."""
        costs = endpoint_costs(candidates.candidates, ctx, self.info.observation_dim)
        if self.guide is not None:
            costs = costs + self.guide(candidates.x).float().cpu().view(costs.shape).numpy()
        return costs

    def trajectories(self, candidates: _Denoised, ctx: PlanContext) -> np.ndarray:
        return candidates.candidates


class DiffuserPlanner(SamplingPlanner):
    """Diffuser on Maze2D: DDPM (or DDIM) denoising with start/goal inpainting, K candidates in one batch."""

    name = "diffuser"

    def __init__(
        self,
        model: nn.Module,
        info: CheckpointInfo,
        num_candidates: int,
        *,
        sampler: DDPMSampler | DDIMSampler | None = None,
        guide: Guide | None = None,
        guide_scale: float = 0.1,
        guide_steps: int = 1,
    ):
        config = info.run.diffusion
        super().__init__(
            model,
            info,
            num_candidates,
            sampler=sampler if sampler is not None else build_diffusion_sampler(config),
            inpaint=config.inpaint,
            guide=guide,
            guide_scale=guide_scale,
            guide_steps=guide_steps,
        )
