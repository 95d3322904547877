"""Temporal 1-D U-Net with FiLM conditioning.

Follows Diffuser's TemporalUnet (janner2022diffuser, `diffuser/models/temporal.py`) and the paper's
generator (imle_gmpc.tex, section IV-C): residual blocks of Conv1d -> GroupNorm -> FiLM -> Mish, twice,
plus a 1x1 residual convolution; stride-2 convolutions down, transposed convolutions up, skip connections.
Deviations: no diffusion time embedding (the IMLE generator has none; the diffusion family adds one
through the condition); FiLM is applied as `gamma(c) * x + beta(c)` with gamma initialised at 1; Mish is
computed in closed form (imlectl/models/activations.py), the same function at a fraction of the cost. With
`model.attention` each level and the middle get Diffuser's linear attention layer (imlectl/models/attention.py);
they are held apart from the levels' blocks, so a network without them has the same parameter names as before.

Memory layout (`set_layout`, a run-time choice for training and planners, not part of the weights):
"channels-first" runs on (B, C, H) tensors; "channels-last" on (B, C, 1, H) tensors in channels-last memory,
the Conv1d weights applied as (1, k) Conv2d kernels (oneDNN's convolutions are several times faster in that
layout at large batches and in bfloat16, slower at batch 1 and in float32 at wide layers); "time-major" on
(B, H, C) tensors with every convolution one GEMM (imlectl/models/time_major.py; the fastest layout under the
compiled graph, from batch 1 to 64). docs/benchmarks.md has the measurements.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from imlectl.config import UNetConfig, check_layout
from imlectl.errors import ConfigError
from imlectl.models import time_major
from imlectl.models.activations import Mish
from imlectl.models.attention import LinearAttentionBlock
from imlectl.models.conditioning import per_sample


class LayoutNetwork(nn.Module):
    """A network that runs in any of config.LAYOUTS, chosen by `memory_layout` (module docstring; not saved with
    the weights): TemporalUNet and the value function. `wide_gemm_dtype` (precision "mixed",
    imlectl/models/precision.py): the dtype the time-major layout multiplies its wide convolutions in; None: the
    activations'."""

    def __init__(self) -> None:
        super().__init__()
        self.memory_layout: str = "channels-first"
        self.wide_gemm_dtype: torch.dtype | None = None


def set_layout(model: nn.Module, layout: str) -> None:
    """Run every `LayoutNetwork` inside `model` (TemporalUNet, ValueFunction) in `layout`.

    `layout` is one of config.LAYOUTS: channels-first, channels-last, time-major (module docstring).
    """
    check_layout(layout)
    for module in model.modules():
        if layout == "time-major" and isinstance(module, LinearAttentionBlock):
            raise ConfigError("model.attention: the time-major layout has no attention path; use channels-first")
        if isinstance(module, LayoutNetwork):
            module.memory_layout = layout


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
        film = per_sample(self.film(cond), x.shape[0])
        gamma1, beta1, gamma2, beta2 = film.view(*film.shape, *(1,) * (x.dim() - 2)).chunk(4, dim=1)
        h = self.act(torch.addcmul(beta1, gamma1, self.norm1(conv(self.conv1, x))))
        h = self.act(torch.addcmul(beta2, gamma2, self.norm2(conv(self.conv2, h))))
        return h + (x if isinstance(self.residual, nn.Identity) else conv(self.residual, x))


def conv(module: nn.Conv1d | nn.ConvTranspose1d, x: torch.Tensor) -> torch.Tensor:
    """The 1-D (transposed) convolution `module` on x (B, C, H), or on x (B, C, 1, H) as a (1, k) 2-D one."""
    if x.dim() == 3:
        return module(x)
    weight, stride, padding = module.weight.unsqueeze(2), (1, module.stride[0]), (0, module.padding[0])
    if isinstance(module, nn.ConvTranspose1d):
        return F.conv_transpose2d(x, weight, module.bias, stride, padding)
    return F.conv2d(x, weight, module.bias, stride, padding)


class TemporalUNet(LayoutNetwork):
    """FiLM-conditioned temporal U-Net: input (B, C_in, H) and condition (B_c, cond_in) -> (B, H, D_out).

    B_c divides B; each condition row serves B / B_c consecutive inputs (`per_sample`), B_c = B as usual.
    """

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
        attend = lambda channels: [LinearAttentionBlock(channels)] if c.attention else []  # noqa: E731
        self.down_attention = nn.ModuleList([a for _, d_out in pairs for a in attend(d_out)])
        self.mid_attention = nn.ModuleList(attend(dims[-1]))
        self.up_attention = nn.ModuleList([a for d_in, _ in reversed(pairs[1:]) for a in attend(d_in)])
        self.head = nn.Sequential(
            nn.Conv1d(c.base_dim, c.base_dim, c.kernel_size, padding=c.kernel_size // 2),
            nn.GroupNorm(c.groups, c.base_dim),
            Mish(),
            nn.Conv1d(c.base_dim, out_dim, 1),
        )

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        if self.memory_layout == "time-major":
            return time_major.unet_forward(self, x, cond, self.wide_gemm_dtype)
        channels_last = self.memory_layout == "channels-last"
        emb = self.cond_encoder(cond)
        if channels_last:
            x = x.unsqueeze(2).contiguous(memory_format=torch.channels_last)
        skips = []
        for level, (block1, block2, downsample) in enumerate(self.down):
            x = _attend(self.down_attention, level, block2(block1(x, emb), emb))
            skips.append(x)
            x = x if isinstance(downsample, nn.Identity) else conv(downsample, x)
        x = self.mid2(_attend(self.mid_attention, 0, self.mid1(x, emb)), emb)
        for level, (block1, block2, upsample) in enumerate(self.up):
            x = torch.cat([x, skips.pop()], dim=1)
            x = conv(upsample, _attend(self.up_attention, level, block2(block1(x, emb), emb)))
        head_conv, head_norm, head_act, head_out = self.head
        x = conv(head_out, head_act(head_norm(conv(head_conv, x))))
        if channels_last:
            x = x.squeeze(2)  # (B, D_out, 1, H) -> (B, D_out, H)
        return x.transpose(1, 2)


def _attend(layers: nn.ModuleList, level: int, x: torch.Tensor) -> torch.Tensor:
    """Level `level`'s attention layer applied to x, or x itself in a network without attention."""
    return layers[level](x) if len(layers) else x
