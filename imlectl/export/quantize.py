"""int8 generators for the ONNX Runtime planner (`imlectl export onnx --quantize int8 --calibration WINDOWS`), and
the quantization of the torch planners' int8 networks (imlectl/export/int8_network.py).

ONNX Runtime's post-training static quantization (`quant_pre_process`, then `quantize_static`), QDQ format: every
Conv and Gemm of the float32 export (the convolutions; the FiLM and condition linears) gets int8 weights
(symmetric, one scale per output channel, in 7 bits: without VNNI, ORT's uint8 x int8 products saturate with
8-bit weights) and uint8 inputs (asymmetric, one scale per tensor); ONNX Runtime fuses them into QLinearConv
and QGemm kernels when it loads the file. ConvTranspose (no integer kernel in ORT's CPU provider), GroupNorm,
FiLM's affine and Mish stay float32, and so do the graph's inputs and output: the planner
(imlectl/planners/onnx_runtime.py) runs the file unchanged.

Calibration (MinMax ranges): the conditions (start, goal) of `calibration_windows` training windows drawn with
`seed`, each with a standard-normal latent from the same seed, the inputs a plan feeds the network. The same
windows, count and seed give the same bytes. The record of what was done is in the model's `metadata_props` under
QUANTIZATION_KEY, beside the float32 export's `imlectl` one. docs/deploy.md has the measurements.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.precision import INT8
from imlectl.planners.int8 import DEFAULT_CALIBRATION_WINDOWS, windows_calibration
from imlectl.planners.onnx_runtime import QUANTIZATION_KEY

QUANTIZATIONS: Final = (INT8,)  # `export onnx --quantize`
QUANTIZED_OPS: Final = ("Conv", "Gemm")  # the convolutions and the FiLM / condition linears; not ConvTranspose
_CALIBRATION_BATCH: Final = 32  # rows per calibration run


@dataclass(frozen=True)
class Quantization:
    """How `export_onnx` quantizes: `dtype` (QUANTIZATIONS), calibrated on `calibration_windows` windows of the
    windows artifact `calibration` (the run's training data), drawn with `seed`; ConfigError for a bad setting."""

    dtype: str
    calibration: Path | None
    calibration_windows: int = DEFAULT_CALIBRATION_WINDOWS
    seed: int = 0

    def __post_init__(self) -> None:
        if self.dtype not in QUANTIZATIONS:
            raise ConfigError(f"unknown `quantize` {self.dtype!r}; known: {', '.join(QUANTIZATIONS)}")
        if self.calibration is None:
            raise ConfigError(f"`quantize` {self.dtype} needs `calibration`, the run's training windows")
        if self.calibration_windows <= 0:
            raise ConfigError(f"`calibration_windows` must be > 0, got {self.calibration_windows}")


def quantization_options(
    dtype: str | None, calibration: Path | None, windows: int | None, seed: int
) -> Quantization | None:
    """The Quantization the options ask for, None for a float32 export; ConfigError for calibration options
    without `quantize`."""
    if dtype is None:
        if calibration is not None or windows is not None:
            raise ConfigError("`calibration` and `calibration_windows` are for `quantize` int8; add it or drop them")
        return None
    return Quantization(dtype, calibration, DEFAULT_CALIBRATION_WINDOWS if windows is None else windows, seed)


def quantize_model(model: bytes, info: CheckpointInfo, latent_dim: int, quantization: Quantization) -> bytes:
    """The int8 QDQ model of the float32 export `model`, calibrated as `quantization` says, with its record."""
    assert quantization.calibration is not None  # Quantization checks it
    calibration = windows_calibration(
        quantization.calibration, info, latent_dim, quantization.calibration_windows, quantization.seed
    )
    proto = quantize_int8(model, calibration.inputs)
    entry = proto.metadata_props.add()
    entry.key, entry.value = QUANTIZATION_KEY, json.dumps(qdq_record(calibration.record), sort_keys=True)
    return proto.SerializeToString()


def qdq_record(calibration: dict[str, Any]) -> dict[str, Any]:
    """The record of what `quantize_int8` does, with `calibration`, the record of the inputs it was calibrated on."""
    return {
        "dtype": INT8,
        "format": "QDQ",
        "tool": "onnxruntime.quantization.quantize_static",
        "ops": list(QUANTIZED_OPS),
        "weights": "int8 in 7 bits (reduce_range), symmetric, per output channel",
        "activations": "uint8, asymmetric, per tensor",
        "calibration": calibration,
    }


def quantize_int8(model: bytes, inputs: dict[str, np.ndarray], exclude: Sequence[str] = ()) -> Any:
    """ONNX Runtime's static QDQ quantization of the float32 `model` (QUANTIZED_OPS, but not the nodes named in
    `exclude`), its ranges calibrated (MinMax) on `inputs`; the onnx.ModelProto."""
    import onnx

    try:
        from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process
    except ImportError:
        raise ConfigError(
            "`quantize` needs onnxruntime, which is not installed; install the deploy extra in its own environment: "
            "pip install 'imlectl[deploy]' (docs/deploy.md)"
        ) from None

    with tempfile.TemporaryDirectory(prefix="imlectl-quantize-") as folder:
        source, prepared, target = (Path(folder) / name for name in ("fp32.onnx", "prepared.onnx", "int8.onnx"))
        source.write_bytes(model)
        quant_pre_process(source, prepared, skip_symbolic_shape=True)  # shape inference and folding, as ORT asks
        quantize_static(
            prepared,
            target,
            _Batches(inputs),
            quant_format=QuantFormat.QDQ,
            op_types_to_quantize=list(QUANTIZED_OPS),
            nodes_to_exclude=list(exclude),
            per_channel=True,
            reduce_range=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            calibrate_method=CalibrationMethod.MinMax,
        )
        return onnx.load(target)


class _Batches:
    """ONNX Runtime's CalibrationDataReader over `inputs` in _CALIBRATION_BATCH-row feeds."""

    def __init__(self, inputs: dict[str, np.ndarray]):
        count = len(next(iter(inputs.values())))
        self._feeds: Iterator[dict[str, np.ndarray]] = iter(
            [{k: v[i : i + _CALIBRATION_BATCH] for k, v in inputs.items()} for i in range(0, count, _CALIBRATION_BATCH)]
        )

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._feeds, None)
