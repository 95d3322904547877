"""Diffuser's linear attention over time, the U-Net's optional attention layers (`model.attention`).

Diffuser's TemporalUnet (janner2022diffuser, `diffuser/models/temporal.py`, `diffuser/models/helpers.py`), with
`attention=True` as its halfcheetah config and the paper's code set it, adds `Residual(PreNorm(LinearAttention))`
after the two residual blocks of every level and between the two middle blocks: a layer norm over channels, then
linear attention (Katharopoulos et al. 2020 in the form of lucidrains' implementation: keys softmaxed over time,
queries scaled, 4 heads of 32 channels), added back to its input.
"""

from __future__ import annotations

import torch
from torch import nn

HEADS = 4  # Diffuser's LinearAttention defaults
HEAD_CHANNELS = 32


class ChannelLayerNorm(nn.Module):
    """Layer norm over the channels of (B, C, H) with a gain and bias per channel (Diffuser's LayerNorm)."""

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.gain = nn.Parameter(torch.ones(1, channels, 1))
        self.bias = nn.Parameter(torch.zeros(1, channels, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        var, mean = torch.var_mean(x, dim=1, unbiased=False, keepdim=True)
        return (x - mean) * torch.rsqrt(var + self.eps) * self.gain + self.bias


class LinearAttentionBlock(nn.Module):
    """x + LinearAttention(LayerNorm(x)) on (B, C, H), or on channels-last (B, C, 1, H) the same."""

    def __init__(self, channels: int):
        super().__init__()
        hidden = HEADS * HEAD_CHANNELS
        self.norm = ChannelLayerNorm(channels)
        self.to_qkv = nn.Conv1d(channels, 3 * hidden, 1, bias=False)
        self.to_out = nn.Conv1d(hidden, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 4:  # channels-last (B, C, 1, H)
            return self(x.squeeze(2)).unsqueeze(2).contiguous(memory_format=torch.channels_last)
        batch, _, length = x.shape
        q, k, v = self.to_qkv(self.norm(x)).view(batch, 3 * HEADS, HEAD_CHANNELS, length).chunk(3, dim=1)
        q = q * HEAD_CHANNELS**-0.5
        context = torch.einsum("bhdn,bhen->bhde", k.softmax(dim=-1), v)  # (B, heads, d, e) over time
        out = torch.einsum("bhde,bhdn->bhen", context, q).reshape(batch, HEADS * HEAD_CHANNELS, length)
        return x + self.to_out(out)
