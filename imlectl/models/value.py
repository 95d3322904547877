"""A learned value of a whole trajectory, Diffuser's ValueFunction (janner2022diffuser, `models/temporal.py`).

The U-Net's down path over x (B, H, D), every level halving the length, then two residual blocks that halve
the channels and the length again, then an MLP of the flattened features and the step embedding -> (B,).
Diffuser trains it on noisy trajectories x_t to regress the discounted return, so its gradient can guide
sampling at every step t; the IMLE planner scores clean candidates with t = 0 (paper IV-D: score-ranked MPC).
Deviations: as in the denoiser (imlectl/models/diffusion.py), the step embedding enters each residual block by
FiLM rather than as an added bias; the head's output is multiplied by a fixed `scale` buffer (saved with the
weights), so the network regresses returns of any magnitude in units of about 1.
Memory layouts as the U-Net's (`memory_layout`, imlectl/models/unet.py).
"""

from __future__ import annotations

import torch
from torch import nn

from imlectl.config import UNetConfig, ValueConfig
from imlectl.models import time_major
from imlectl.models.activations import Mish
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.conditioning import per_sample
from imlectl.models.diffusion import SinusoidalEmbedding
from imlectl.models.unet import FiLMResidualBlock, LayoutNetwork, conv


def _halved(length: int) -> int:
    """Length after a stride-2, kernel-3, padding-1 convolution."""
    return (length + 1) // 2


class ValueFunction(LayoutNetwork):
    """Trajectory x (B, H, D) and diffusion step t (B,) or a scalar (one step for all) -> value (B,)."""

    def __init__(self, config: ValueConfig, unet: UNetConfig, horizon: int, transition_dim: int):
        super().__init__()
        dim = config.base_dim
        self.horizon = horizon
        self.transition_dim = transition_dim
        self.time_embedding = SinusoidalEmbedding(dim)
        self.time_mlp = nn.Sequential(nn.Linear(dim, 4 * dim), Mish(), nn.Linear(4 * dim, dim))
        block = lambda i, o: FiLMResidualBlock(i, o, dim, unet.kernel_size, unet.groups)  # noqa: E731
        down = lambda c: nn.Conv1d(c, c, 3, stride=2, padding=1)  # noqa: E731
        dims = [transition_dim, *(dim * m for m in config.dim_mults)]
        length = horizon
        self.levels = nn.ModuleList()
        for d_in, d_out in zip(dims[:-1], dims[1:], strict=True):
            self.levels.append(nn.ModuleList([block(d_in, d_out), block(d_out, d_out), down(d_out)]))
            length = _halved(length)
        mid = dims[-1]
        self.mid = nn.ModuleList([block(mid, mid // 2), down(mid // 2), block(mid // 2, mid // 4), down(mid // 4)])
        length = _halved(_halved(length))
        features = (mid // 4) * length
        self.head = nn.Sequential(nn.Linear(features + dim, features // 2), Mish(), nn.Linear(features // 2, 1))
        # the head predicts value / scale; training sets the scale from its data (imlectl/training/value_objective.py)
        self.register_buffer("scale", torch.ones(()))

    @classmethod
    def from_info(cls, info: CheckpointInfo) -> ValueFunction:
        """The value network of a `value` family checkpoint (`imlectl train --model value`)."""
        return cls(info.run.value, info.run.model, info.run.task.horizon, info.transition_dim)

    def forward(self, x: torch.Tensor, t: torch.Tensor | float = 0.0) -> torch.Tensor:
        t = torch.as_tensor(t, device=x.device)
        # one step for the whole batch (scoring candidates at t = 0): its embedding is computed once and shared
        emb = self.time_mlp(self.time_embedding(t.reshape(-1)).to(x.dtype))  # (1 or B, dim)
        features = (
            time_major.value_features(self, x, emb, self.wide_gemm_dtype)
            if self.memory_layout == "time-major"
            else self._trunk(x, emb)
        )
        return self.head(torch.cat([features, per_sample(emb, x.shape[0])], dim=1)).squeeze(-1) * self.scale

    def _trunk(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        """The convolutional trunk in the channels-first or channels-last layout: x (B, H, D) -> (B, C * L)."""
        h = x.transpose(1, 2)
        if self.memory_layout == "channels-last":
            h = h.unsqueeze(2).contiguous(memory_format=torch.channels_last)
        for block1, block2, downsample in self.levels:
            h = conv(downsample, block2(block1(h, emb), emb))
        block1, down1, block2, down2 = self.mid
        h = conv(down2, block2(conv(down1, block1(h, emb)), emb))
        return h.flatten(1)
