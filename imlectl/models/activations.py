"""Mish (Misra 2019), x tanh(softplus(x)), in a closed form that is several times faster on a CPU.

tanh(softplus(x)) = ((1 + e^x)^2 - 1) / ((1 + e^x)^2 + 1) = 1 - 2 / ((1 + e^x)^2 + 1), so
mish(x) = x - 2 x / ((1 + e^x)^2 + 1): one exp and a few multiply-adds, where torch's `F.mish` kernel
evaluates softplus and tanh (it took a quarter of a batch-64 navigation plan; 4-5x slower than this form on
this machine). For x > 20 e^x is clamped, and the term 2 x / ((1 + e^20)^2 + 1) is below float32 resolution
of x, so the result is x, as `F.mish` gives. It agrees with float64 Mish within 2e-6 on [-100, 100]; its
gradient is the exact one (autograd through the same formula). Exported to ONNX as Exp/Add/Mul/Div/Sub.
"""

from __future__ import annotations

from typing import Final

import torch
from torch import nn

_EXP_CLAMP: Final = 20.0  # above this, float32 mish(x) == x


def mish(x: torch.Tensor) -> torch.Tensor:
    """x tanh(softplus(x)), elementwise; in-place on its own temporaries when no gradient is recorded."""
    g = torch.exp(x.clamp(max=_EXP_CLAMP))
    if torch.onnx.is_in_onnx_export():  # ONNX has no addcdiv
        g = g + 1.0
        return x - 2.0 * x / (g * g + 1.0)
    if torch.is_grad_enabled() and x.requires_grad:
        g = g + 1.0
        return torch.addcdiv(x, x, g * g + 1.0, value=-2.0)
    g.add_(1.0)
    return torch.addcdiv(x, x, g.mul_(g).add_(1.0), value=-2.0)


class Mish(nn.Module):
    """`mish` as a module (drop-in for nn.Mish; no parameters, so checkpoints are unchanged)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return mish(x)
