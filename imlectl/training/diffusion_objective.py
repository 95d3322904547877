"""The DDPM training objective of the diffusion family (Diffuser, janner2022diffuser `GaussianDiffusion.p_losses`).

Each step draws a mini-batch of windows tau^0, steps t ~ U{0..T-1} and noise eps ~ N(0, I), forms
tau^t = sqrt(abar_t) tau^0 + sqrt(1 - abar_t) eps (paper eq. 2), writes the known start and goal into it
(locomotion: the start alone; inpainting, as Diffuser does before the network call), and regresses the
network's output on tau^0 or on eps (paper eq. 4) with an L1 or L2 loss, weighted per window as the cIMLE
objective is: `mean_i w_i * mean_{h,d} m_{h,d} |pred - target|^p`, with m = 0 on the inpainted entries and
m = `action_weight` on the first step's action (Diffuser's loss weights; locomotion 10).

Deviations: Diffuser overwrites the inpainted entries of the prediction with the known values, which zeroes
their loss for x0 prediction but gives them a meaningless target for epsilon prediction; here they are
masked out of the loss in both cases. Diffuser's trainer (2 mini-batches per step, EMA every 10 steps from
step 2,000) is the shared loop's `train.accumulate`, `train.ema_every` and `train.ema_start` in the presets.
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
from imlectl.training.loss_weights import loss_element_weights


def weighted_regression_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor,
    mask: torch.Tensor | None,
    loss: str,
    element_weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """mean_i w_i * mean_{h,d} m_{h,d} err_{i,h,d}, err = |pred - target| (l1) or its square (l2); pred (B, H, D),
    m the product of the (B, H, D) `mask` and the (H, D) `element_weights`, each 1 where None."""
    diff = pred.float() - target
    err = diff.abs() if loss == "l1" else diff.square()
    if mask is not None:
        err = err * mask
    if element_weights is not None:
        err = err * element_weights
    return (weights * err.mean(dim=(1, 2))).mean()


class DiffusionObjective(StatelessObjective):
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
        self.data = data
        self.config = config
        self.batch_size = batch_size
        self.sampler = DDPMSampler(config.num_train_steps, config.schedule)  # only its schedule and add_noise
        self._element_weights = loss_element_weights(data, config.action_weight, "diffusion.action_weight")

    def loss(
        self, batch: int, generator: torch.Generator, autocast: bool = False
    ) -> tuple[torch.Tensor, dict[str, float]]:
        idx = torch.randint(len(self.data), (self.batch_size,), generator=generator)
        traj, cond, weights = self.data.batch(idx)
        t = torch.randint(self.config.num_train_steps, (len(idx),), generator=generator)
        noise = torch.randn(traj.shape, generator=generator)
        traj, cond, weights, t, noise = self.shard.take(traj, cond, weights, t, noise)  # this rank's share
        noisy = self.sampler.add_noise(traj, noise, t)
        mask = None
        if self.config.inpaint:
            known = condition_inpainting(cond, self.data.observation_dim, traj.shape[1], traj.shape[2])
            noisy, mask = known.apply(noisy), ~known.mask
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            pred = self.model(noisy, t, cond)
        target = noise if self.config.predict_epsilon else traj
        loss = weighted_regression_loss(pred, target, weights, mask, self.config.loss, self._element_weights)
        return loss, {"loss": float(loss.detach())}
