"""The int8 forward of a torch planner's network (`runtime.dtype` int8, imlectl/planners/int8.py).

The network's float32 channels-first export (torch.onnx, as imlectl/export/onnx.py traces the generator; the time-
major layout's export ran slower in int8, docs/benchmarks.md) is quantized by ONNX Runtime's static QDQ
quantization as `export onnx --quantize int8` quantizes the generator (imlectl/export/quantize.py), and runs in an
in-memory session on torch's thread count. The graph takes one row per sample for every input; a call's inputs with
fewer rows (the condition a problem's K candidates share, the value function's one step) are repeated per sample
first, as the torch network does (imlectl/models/conditioning.py). Tensors cross as numpy views, no copies of
the latents, trajectories or outputs. This module registers itself as the planners' quantizer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Final

import numpy as np
import torch
from torch import nn

from imlectl.errors import ConfigError
from imlectl.export.onnx import DEFAULT_OPSET, traced_onnx
from imlectl.export.quantize import qdq_record, quantize_int8
from imlectl.export.requirements import DEPLOY_HINT
from imlectl.models.conditioning import per_sample
from imlectl.planners.int8 import register_quantizer
from imlectl.planners.onnx_runtime import create_session

if TYPE_CHECKING:
    import onnxruntime

OUTPUT: Final = "output"  # the graph's one output
_TRACE_ROWS: Final = 2  # rows of the calibration inputs the export traces; any batch works at run time


class OnnxForward:
    """Calls an ONNX Runtime session with torch tensors, as the network's forward: float32 tensor out."""

    def __init__(self, session: onnxruntime.InferenceSession, names: list[str], record: dict[str, Any]):
        self.session = session
        self.names = names  # the forward's arguments, in order
        self.record = record

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        rows = inputs[0].shape[0]
        feed = {name: _rows(x, rows).numpy() for name, x in zip(self.names, inputs, strict=True)}
        return torch.from_numpy(self.session.run([OUTPUT], feed)[0])


def _rows(x: torch.Tensor, rows: int) -> torch.Tensor:
    """`x` (B_c, ...) or a scalar as `rows` rows of float32, each of its rows serving rows / B_c samples."""
    x = x.detach().reshape(1) if x.dim() == 0 else x.detach()
    return per_sample(x, rows).to(torch.float32).contiguous()


def int8_forward(module: nn.Module, inputs: dict[str, torch.Tensor], calibration: dict[str, Any]) -> OnnxForward:
    """`module`'s forward on the int8 QDQ graph of its float32 export, calibrated (MinMax) on `inputs`, its
    forward's arguments by name with one row per sample; `calibration` describes them in the record."""
    try:
        import onnx  # noqa: F401 (the export's)
        import onnxruntime.quantization  # noqa: F401 (the quantizer's)
    except ImportError:
        raise ConfigError(
            f"`runtime.dtype` int8 runs on ONNX Runtime: onnx or onnxruntime is not installed; {DEPLOY_HINT}"
        ) from None
    if any(p.dtype != torch.float32 for p in module.parameters()):
        raise ConfigError("an int8 network is quantized from float32 weights")
    if getattr(module, "memory_layout", "channels-first") != "channels-first":
        raise ConfigError("`runtime.dtype` int8 quantizes the channels-first network (`runtime.layout` channels-first)")
    traced = {name: x[:_TRACE_ROWS] for name, x in inputs.items()}
    model = traced_onnx(module.eval(), traced, OUTPUT, DEFAULT_OPSET)
    proto = quantize_int8(model, {name: np.ascontiguousarray(x.numpy()) for name, x in inputs.items()})
    session = create_session(proto.SerializeToString(), threads=torch.get_num_threads())
    return OnnxForward(session, list(inputs), qdq_record(calibration))


register_quantizer(int8_forward)
