"""What every export (ONNX, AOTInductor) asks of its network and environment, and the facts it records."""

from __future__ import annotations

from typing import Any

import torch

from imlectl import __version__
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.imle import IMLEGenerator
from imlectl.planners.onnx_runtime import ExportedModelInfo

DEPLOY_HINT = "install the deploy extra in its own environment: pip install 'imlectl[deploy]' (docs/deploy.md)"


def check_exportable(model: torch.nn.Module, num_candidates: int | None) -> None:
    """ConfigError unless `model` is a float32 IMLE generator and `num_candidates` (if given) is positive."""
    if num_candidates is not None and num_candidates <= 0:
        raise ConfigError(f"`num_candidates` must be > 0, got {num_candidates}")
    if not isinstance(model, IMLEGenerator):
        raise ConfigError(f"only imle generators are exported, got {type(model).__name__}")
    if any(p.dtype != torch.float32 for p in model.parameters()):
        raise ConfigError("an export needs float32 weights (`runtime.dtype` fp32)")


def generator_facts(
    model: IMLEGenerator, info: CheckpointInfo, num_candidates: int | None, source: dict[str, str] | None
) -> ExportedModelInfo:
    """What an exported generator says about itself (its metadata): shapes, normaliser, step, default K
    (`num_candidates`, else the run's `plan.num_candidates`) and the source checkpoint."""
    return ExportedModelInfo(
        family=info.family,
        env=info.env,
        observation_dim=info.observation_dim,
        transition_dim=info.transition_dim,
        condition_dim=info.condition_dim,
        latent_dim=model.latent_dim,
        horizon=model.horizon,
        normalizer_low=info.normalizer.low,
        normalizer_high=info.normalizer.high,
        step=info.step,
        num_candidates=num_candidates or info.run.plan.num_candidates,
        imlectl_version=__version__,
        source=source or {},
    )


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
