"""The value family's objective: Diffuser's ValueDiffusion (janner2022diffuser, `models/diffusion.py`).

Each step draws a mini-batch of windows tau^0 with their discounted returns-to-go R (imlectl/datasets/windows.py),
a diffusion step t ~ U{0..T-1} of the run's diffusion schedule and noise eps, forms
tau^t = sqrt(abar_t) tau^0 + sqrt(1 - abar_t) eps, writes the known start into it (Diffuser's
apply_conditioning), and regresses V(tau^t, t) on R with a squared error. The value so trained guides the
Diffuser planner at every step t and ranks the IMLE planner's clean candidates at t = 0 (paper IV-D).
Deviation: the error is divided by a fixed scale, the mean |R| of the training windows, which the network's
`scale` buffer also multiplies its head by (imlectl/models/value.py), so one learning rate suits every dataset;
Diffuser regresses the raw returns.
"""

from __future__ import annotations

import torch
from torch import nn

from imlectl.config import DiffusionConfig
from imlectl.models.diffusion import condition_inpainting
from imlectl.models.samplers import DDPMSampler
from imlectl.training.data import WindowTensors
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.loop import StatelessObjective


def value_scale(data: WindowTensors) -> float:
    """The fixed scale of the value targets: the mean absolute return-to-go of the windows (1 if all are 0)."""
    scale = float(data.returns(torch.arange(len(data))).abs().mean())
    return scale if scale > 0 else 1.0


class ValueObjective(StatelessObjective):
    """`loss(step, generator, autocast) -> (loss, metrics)` for the training loop."""

    def __init__(
        self,
        model: nn.Module,
        data: WindowTensors,
        config: DiffusionConfig,
        batch_size: int,
        shard: Shard = SINGLE_PROCESS,
    ):
        self.model = model
        self.shard = shard
        self.scale = value_scale(data)
        with torch.no_grad():
            model.scale.fill_(self.scale)  # saved with the weights; the same on resume (the same data)
        self.data = data
        self.batch_size = batch_size
        self.num_steps = config.num_train_steps
        self.sampler = DDPMSampler(config.num_train_steps, config.schedule)  # only its schedule and add_noise

    def loss(
        self, batch: int, generator: torch.Generator, autocast: bool = False
    ) -> tuple[torch.Tensor, dict[str, float]]:
        idx = torch.randint(len(self.data), (self.batch_size,), generator=generator)
        traj, cond, _ = self.data.batch(idx)
        t = torch.randint(self.num_steps, (len(idx),), generator=generator)
        noise = torch.randn(traj.shape, generator=generator)
        idx, traj, cond, t, noise = self.shard.take(idx, traj, cond, t, noise)  # this rank's share
        noisy = self.sampler.add_noise(traj, noise, t)
        noisy = condition_inpainting(cond, self.data.observation_dim, traj.shape[1], traj.shape[2]).apply(noisy)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            pred = self.model(noisy, t)
        loss = ((pred.float() - self.data.returns(idx)) / self.scale).square().mean()
        return loss, {"loss": float(loss.detach())}
