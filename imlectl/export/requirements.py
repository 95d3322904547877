"""What every ONNX export asks of its network and its environment, checked in one place."""

from __future__ import annotations

from typing import Any

import torch

from imlectl.errors import ConfigError
from imlectl.models.imle import IMLEGenerator

DEPLOY_HINT = "install the deploy extra in its own environment: pip install 'imlectl[deploy]' (docs/deploy.md)"


def check_exportable(model: torch.nn.Module, num_candidates: int | None) -> None:
    """ConfigError unless `model` is a float32 IMLE generator and `num_candidates` (if given) is positive."""
    if num_candidates is not None and num_candidates <= 0:
        raise ConfigError(f"`num_candidates` must be > 0, got {num_candidates}")
    if not isinstance(model, IMLEGenerator):
        raise ConfigError(f"ONNX export supports imle generators only, got {type(model).__name__}")
    if any(p.dtype != torch.float32 for p in model.parameters()):
        raise ConfigError("ONNX export needs float32 weights (`runtime.dtype` fp32)")


def onnx_module(*, dynamo: bool = False) -> Any:
    """The `onnx` module; ConfigError with the install hint when it (or, for the torch.export-based exporter,
    `onnxscript`) is missing."""
    try:
        import onnx

        if dynamo:
            import onnxscript  # noqa: F401 (the torch.export-based exporter's)
    except ImportError:
        needed = "onnx and onnxscript are" if dynamo else "onnx is"
        raise ConfigError(f"{needed} not installed; {DEPLOY_HINT}") from None
    return onnx
