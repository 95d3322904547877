"""Model families by name: how to build a family's network from a checkpoint, and load its EMA weights."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from torch import nn

from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo, check_weights, load_ema_weights, read_checkpoint_info
from imlectl.models.diffusion import TemporalDenoiser
from imlectl.models.flow import TemporalVelocityField
from imlectl.models.imle import IMLEGenerator
from imlectl.models.value import ValueFunction

MODEL_BUILDERS: dict[str, Callable[[CheckpointInfo], nn.Module]] = {
    "imle": IMLEGenerator.from_info,
    "diffusion": TemporalDenoiser.from_info,
    "cfm": TemporalVelocityField.from_info,
    "value": ValueFunction.from_info,
}


def build_model(info: CheckpointInfo) -> nn.Module:
    """An untrained network of the checkpoint's family and architecture."""
    if info.family not in MODEL_BUILDERS:
        raise ConfigError(f"unknown model family {info.family!r}; known: {', '.join(MODEL_BUILDERS)}")
    return MODEL_BUILDERS[info.family](info)


def load_model(run_dir: Path) -> tuple[nn.Module, CheckpointInfo]:
    """The network of a run with its EMA weights (the ones planning uses), in eval mode."""
    info = read_checkpoint_info(run_dir)
    model = build_model(info)
    weights = load_ema_weights(run_dir)
    check_weights(model, weights, Path(run_dir) / "ema.safetensors")
    model.load_state_dict(weights)
    return model.eval(), info
