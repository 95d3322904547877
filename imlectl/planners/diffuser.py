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
from imlectl.planners.base import Plan, PlanContext, PlanTimings

Guide = Callable[[torch.Tensor], torch.Tensor]  # normalised trajectories (N, H, D) -> costs (N,)


class SamplingPlanner:
    """Shared loop of the iterative (diffusion, flow) planners around a sampler with its timesteps set."""

    name = "sampling"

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
        self.model = model.eval()
        self.sampler = sampler
        self.info = info
        self.num_candidates = num_candidates
        self.inpaint = inpaint
        self.guide = guide
        self.guide_scale = guide_scale
        self.guide_steps = guide_steps
        self._obs_norm = info.normalizer.sliced(0, info.observation_dim)
        self._normalizer = info.normalizer

    def reset(self) -> None:  # noqa: B027 (the protocol's reset; sampling planners keep no state)
        """Stateless: nothing to reset."""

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

    @torch.no_grad()
    def plan(self, ctx: PlanContext, *, generator: torch.Generator | None = None) -> Plan:
        if ctx.goal is None:
            raise ValueError(f"the {self.name} Maze2D planner needs a goal")
        begin = time.perf_counter()
        weight = next(self.model.parameters())
        device, dtype = weight.device, weight.dtype  # the sampler runs in float32, the network in its own dtype
        k, horizon, dim = self.num_candidates, self.info.run.task.horizon, self.info.transition_dim
        start = torch.from_numpy(self._obs_norm.normalize(ctx.observation)).to(device)
        goal = torch.from_numpy(self._obs_norm.normalize(ctx.goal)).to(device)
        cond = torch.cat([start, goal], dim=1).repeat_interleave(k, dim=0)  # (B K, 2 O)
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
        generated = time.perf_counter()
        obs = self.info.observation_dim
        first_gap = np.linalg.norm(candidates[:, :, 0, :obs] - ctx.observation[:, None], axis=-1)
        last_gap = np.linalg.norm(candidates[:, :, -1, :obs] - ctx.goal[:, None], axis=-1)
        costs = first_gap + last_gap
        if self.guide is not None:
            costs = costs + self.guide(x).float().cpu().view(batch, k).numpy()
        best = costs.argmin(axis=1)
        trajectory = candidates[np.arange(batch), best]
        done = time.perf_counter()
        generate_ms = (generated - begin - guide_s) * 1e3
        return Plan(trajectory, candidates, costs, PlanTimings(generate_ms, guide_s * 1e3, (done - generated) * 1e3))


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
