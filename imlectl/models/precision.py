"""Network precisions of the planners (`--dtype`): fp32, bf16, and mixed.

- "fp32": float32 weights and activations.
- "bf16": the weights cast to bfloat16; inputs follow them (AMX makes the products fast on recent Xeons).
- "mixed": float32 weights and activations, but the matrix products of the wide convolutions (at least
  time_major.WIDE_CHANNELS input channels) in bfloat16 with float32 accumulation. On this machine's AMX a bfloat16 GEMM
  of K >= 128 is 2.5-5x faster than float32, while narrow ones (K <= 32) are slower, bound by a fixed cost per
  call; and the narrow layers, GroupNorm and the conditioning carry most of the bf16 rounding error of a
  small network (docs/benchmarks.md: the navigation generator's controls move 0.3 % in "mixed", 2.5 % in
  "bf16"). The products are the time-major layout's (imlectl/models/time_major.py), so "mixed" needs it.
"""

from __future__ import annotations

from typing import Final

import torch
from torch import nn

from imlectl.errors import ConfigError
from imlectl.models.unet import LayoutNetwork

PRECISIONS: Final[dict[str, torch.dtype]] = {"fp32": torch.float32, "bf16": torch.bfloat16, "mixed": torch.float32}
INT8: Final = "int8"  # not a torch precision: the ONNX planner's quantized graph (imlectl/export/quantize.py)


def check_precision(precision: str, layout: str) -> None:
    """ConfigError for an unknown precision, or "mixed" outside the time-major layout."""
    if precision == INT8:
        raise ConfigError(
            "`runtime.dtype` int8 is an ONNX file's: export it with `quantize` int8 and run the .onnx file as "
            "`checkpoint` with `planner` imle-onnx (docs/deploy.md)"
        )
    if precision not in PRECISIONS:
        raise ConfigError(f"unknown dtype {precision!r}; known: {', '.join(PRECISIONS)}")
    if precision == "mixed" and layout != "time-major":
        raise ConfigError(
            f"`runtime.dtype` mixed runs in the time-major layout's GEMMs; use `runtime.layout` time-major, "
            f"not {layout}"
        )


def set_precision(model: nn.Module, precision: str, device: torch.device | str = "cpu") -> nn.Module:
    """Move `model` to `device` in `precision`'s weight dtype; under "mixed", every LayoutNetwork inside it
    multiplies its wide convolutions (time_major.WIDE_CHANNELS input channels or more) in bfloat16
    (`wide_gemm_dtype`)."""
    model = model.to(device=device, dtype=PRECISIONS[precision])
    for module in model.modules():
        if isinstance(module, LayoutNetwork):
            module.wide_gemm_dtype = torch.bfloat16 if precision == "mixed" else None
    return model
