"""The conditional flow matching objective (Lipman et al. 2023, eq. 23; the paper's CFM baseline).

Each step draws a mini-batch of windows x1, noise x0 ~ N(0, I) and tau ~ U(0, 1), forms the point
x_tau = (1 - (1 - sigma_min) tau) x0 + tau x1 of the conditional path, writes the known start and goal into
it (inpainting, as the diffusion family and the CFM planner do), and regresses the network's velocity on
u = x1 - (1 - sigma_min) x0 with an L1 or L2 loss, masked on the inpainted entries and weighted per window
as the cIMLE objective is.

Deviation: the paper's navigation CFM generates controls with a transformer (docs/sources.md, "CFM-MPPI"); here
the objective trains the shared temporal U-Net on whole trajectories, as Diffuser does on Maze2D.
"""

from __future__ import annotations

import torch
from torch import nn

from imlectl.config import FlowConfig
from imlectl.models.diffusion import condition_inpainting
from imlectl.models.samplers import FlowEulerSampler
from imlectl.training.data import WindowTensors
from imlectl.training.diffusion_objective import weighted_regression_loss
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.loop import StatelessObjective


class FlowMatchingObjective(StatelessObjective):
    """`loss(step, generator, autocast) -> (loss, metrics)` for the training loop."""

    def __init__(
        self,
        model: nn.Module,
        data: WindowTensors,
        config: FlowConfig,
        batch_size: int,
        shard: Shard = SINGLE_PROCESS,
    ):
        self.model = model
        self.shard = shard
        self.data = data
        self.config = config
        self.batch_size = batch_size
        self.sampler = FlowEulerSampler(config.schedule, config.sigma_min)  # only its path and target velocity

    def loss(
        self, batch: int, generator: torch.Generator, autocast: bool = False
    ) -> tuple[torch.Tensor, dict[str, float]]:
        idx = torch.randint(len(self.data), (self.batch_size,), generator=generator)
        traj, cond, weights = self.data.batch(idx)
        noise = torch.randn(traj.shape, generator=generator)
        tau = torch.rand(len(idx), generator=generator)
        traj, cond, weights, noise, tau = self.shard.take(traj, cond, weights, noise, tau)  # this rank's share
        x_tau = self.sampler.add_noise(traj, noise, tau)
        mask = None
        if self.config.inpaint:
            obs = self.data.observation_dim
            known = condition_inpainting(cond, obs, traj.shape[1], traj.shape[2])
            x_tau, mask = known.apply(x_tau), ~known.mask
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            velocity = self.model(x_tau, tau, cond)
        target = self.sampler.target_velocity(traj, noise)
        loss = weighted_regression_loss(velocity, target, weights, mask, self.config.loss)
        return loss, {"loss": float(loss.detach())}
