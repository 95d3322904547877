"""Network precisions of the planners (`--dtype`): fp32, bf16, mixed, and int8.

- "fp32": float32 weights and activations.
- "bf16": the weights cast to bfloat16; inputs follow them (AMX makes the products fast on recent Xeons).
- "mixed": float32 weights and activations, but the matrix products of the wide convolutions (at least
  time_major.WIDE_CHANNELS input channels) in bfloat16 with float32 accumulation. On this machine's AMX a bfloat16 GEMM
  of K >= 128 is 2.5-5x faster than float32, while narrow ones (K <= 32) are slower, bound by a fixed cost per
  call; and the narrow layers, GroupNorm and the conditioning carry most of the bf16 rounding error of a
  small network (docs/benchmarks.md: the navigation generator's controls move 0.3 % in "mixed", 2.5 % in
  "bf16"). The products are the time-major layout's (imlectl/models/time_major.py), so "mixed" needs it.
- "int8": the torch network keeps float32 weights, and its forward runs ONNX Runtime's static QDQ int8 graph of
  its channels-first export instead (imlectl/planners/int8.py): channels-first, eager (the torch code around
  the network), on the CPU. The locomotion imle planner's networks and the navigation imle / imle-mppi
  generator run so; an `export onnx --quantize int8`
  file is the ONNX planner's int8 graph.
"""

from __future__ import annotations

from typing import Final

import torch
from torch import nn

from imlectl.errors import ConfigError
from imlectl.models.unet import LayoutNetwork

INT8: Final = "int8"  # the network's forward on ONNX Runtime's int8 graph (imlectl/planners/int8.py)
# each precision's torch weight dtype (int8: the torch network's, float32; its int8 weights are the ONNX graph's)
PRECISIONS: Final[dict[str, torch.dtype]] = {
    "fp32": torch.float32,
    "bf16": torch.bfloat16,
    "mixed": torch.float32,
    INT8: torch.float32,
}


def check_precision(precision: str, layout: str) -> None:
    """ConfigError for an unknown precision, "mixed" outside the time-major layout, or "int8" outside the
    channels-first one."""
    if precision == INT8 and layout != "channels-first":
        raise ConfigError(
            f"`runtime.dtype` int8 runs the int8 ONNX graph of the channels-first network; use `runtime.layout` "
            f"channels-first, not {layout}"
        )
    if precision not in PRECISIONS:
        raise ConfigError(f"unknown dtype {precision!r}; known: {', '.join(PRECISIONS)}")
    if precision == "mixed" and layout != "time-major":
        raise ConfigError(
            f"`runtime.dtype` mixed runs in the time-major layout's GEMMs; use `runtime.layout` time-major, "
            f"not {layout}"
        )


def check_int8_runtime(graph: str, device: str) -> None:
    """ConfigError for a graph or device the int8 network cannot run with (ONNX Runtime, on the CPU)."""
    if graph != "eager":
        raise ConfigError(f"`runtime.dtype` int8 runs the network on ONNX Runtime; `runtime.graph` {graph} is torch's")
    if device != "cpu":
        raise ConfigError(f"`runtime.dtype` int8 runs on the CPU; `runtime.device` {device} is not supported")


def set_precision(model: nn.Module, precision: str, device: torch.device | str = "cpu") -> nn.Module:
    """Move `model` to `device` in `precision`'s weight dtype; under "mixed", every LayoutNetwork inside it
    multiplies its wide convolutions (time_major.WIDE_CHANNELS input channels or more) in bfloat16
    (`wide_gemm_dtype`)."""
    model = model.to(device=device, dtype=PRECISIONS[precision])
    for module in model.modules():
        if isinstance(module, LayoutNetwork):
            module.wide_gemm_dtype = torch.bfloat16 if precision == "mixed" else None
    return model
