"""Model families' networks: build a family's network from a checkpoint (`Family.network`), load its EMA weights."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from torch import nn

from imlectl.families import family_spec, resolve
from imlectl.models.checkpoint import CheckpointInfo, check_weights, load_ema_weights, read_checkpoint_info


def network_builder(family: str) -> Callable[[CheckpointInfo], nn.Module]:
    """The builder of family `family`'s network (its spec's `network`, a path under imlectl.models)."""
    return resolve(family_spec(family).network, "imlectl.models")


def build_model(info: CheckpointInfo) -> nn.Module:
    """An untrained network of the checkpoint's family and architecture."""
    return network_builder(info.family)(info)


def load_model(run_dir: Path) -> tuple[nn.Module, CheckpointInfo]:
    """The network of a run with its EMA weights (the ones planning uses), in eval mode."""
    info = read_checkpoint_info(run_dir)
    model = build_model(info)
    weights = load_ema_weights(run_dir)
    check_weights(model, weights, Path(run_dir) / "ema.safetensors")
    model.load_state_dict(weights)
    return model.eval(), info
