"""Temporal 1-D U-Net with FiLM conditioning.

Follows Diffuser's TemporalUnet (janner2022diffuser, `diffuser/models/temporal.py`) and the paper's
generator (imle_gmpc.tex, section IV-C): residual blocks of Conv1d -> GroupNorm -> FiLM -> Mish, twice,
plus a 1x1 residual convolution; stride-2 convolutions down, transposed convolutions up, skip connections.
Deviations: no diffusion time embedding (the IMLE generator has none; the diffusion family adds one
through the condition); FiLM is applied as `gamma(c) * x + beta(c)` with gamma initialised at 1; Mish is
computed in closed form (imlectl/models/activations.py), the same function at a fraction of the cost.
"""

from __future__ import annotations

import torch
from torch import nn

from imlectl.config import UNetConfig
from imlectl.models.activations import Mish


class FiLMResidualBlock(nn.Module):
    """Two Conv1d -> GroupNorm -> FiLM -> Mish blocks with a residual connection. (B, C_in, H) -> (B, C_out, H)."""

    def __init__(self, in_channels: int, out_channels: int, cond_dim: int, kernel_size: int, groups: int):
        super().__init__()
        padding = kernel_size // 2
        self.conv1 = nn.Conv1d(in_channels, out_channels, kernel_size, padding=padding)
        self.norm1 = nn.GroupNorm(groups, out_channels)
        self.conv2 = nn.Conv1d(out_channels, out_channels, kernel_size, padding=padding)
        self.norm2 = nn.GroupNorm(groups, out_channels)
        self.film = nn.Linear(cond_dim, 4 * out_channels)  # (gamma1, beta1, gamma2, beta2)
        nn.init.zeros_(self.film.weight)
        with torch.no_grad():
            self.film.bias.zero_()
            self.film.bias[:out_channels] = 1.0
            self.film.bias[2 * out_channels : 3 * out_channels] = 1.0
        self.residual = nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()
        self.act = Mish()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        gamma1, beta1, gamma2, beta2 = self.film(cond).unsqueeze(-1).chunk(4, dim=1)
        h = self.act(gamma1 * self.norm1(self.conv1(x)) + beta1)
        h = self.act(gamma2 * self.norm2(self.conv2(h)) + beta2)
        return h + self.residual(x)


class TemporalUNet(nn.Module):
    """FiLM-conditioned temporal U-Net: input (B, C_in, H) and condition (B, cond_in) -> (B, H, D_out)."""

    def __init__(self, config: UNetConfig, in_channels: int, out_dim: int, cond_in: int):
        super().__init__()
        c = config
        self.cond_encoder = nn.Sequential(
            nn.Linear(cond_in, c.cond_dim), Mish(), nn.Linear(c.cond_dim, c.cond_dim), Mish()
        )
        dims = [in_channels, *(c.base_dim * m for m in c.dim_mults)]
        pairs = list(zip(dims[:-1], dims[1:], strict=True))
        block = lambda i, o: FiLMResidualBlock(i, o, c.cond_dim, c.kernel_size, c.groups)  # noqa: E731
        self.down = nn.ModuleList()
        for level, (d_in, d_out) in enumerate(pairs):
            last = level == len(pairs) - 1
            resample = nn.Identity() if last else nn.Conv1d(d_out, d_out, 3, stride=2, padding=1)
            self.down.append(nn.ModuleList([block(d_in, d_out), block(d_out, d_out), resample]))
        self.mid1 = block(dims[-1], dims[-1])
        self.mid2 = block(dims[-1], dims[-1])
        self.up = nn.ModuleList()
        for d_in, d_out in reversed(pairs[1:]):
            resample = nn.ConvTranspose1d(d_in, d_in, 4, stride=2, padding=1)
            self.up.append(nn.ModuleList([block(2 * d_out, d_in), block(d_in, d_in), resample]))
        self.head = nn.Sequential(
            nn.Conv1d(c.base_dim, c.base_dim, c.kernel_size, padding=c.kernel_size // 2),
            nn.GroupNorm(c.groups, c.base_dim),
            Mish(),
            nn.Conv1d(c.base_dim, out_dim, 1),
        )

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        emb = self.cond_encoder(cond)
        skips = []
        for block1, block2, downsample in self.down:
            x = block2(block1(x, emb), emb)
            skips.append(x)
            x = downsample(x)
        x = self.mid2(self.mid1(x, emb), emb)
        for block1, block2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(block2(block1(x, emb), emb))
        return self.head(x).transpose(1, 2)
