"""Training objectives by model family; the networks themselves come from `imlectl.models.registry`."""

from __future__ import annotations

from collections.abc import Callable

from torch import nn

from imlectl.config import RunConfig
from imlectl.errors import ConfigError
from imlectl.training.data import WindowTensors
from imlectl.training.diffusion_objective import DiffusionObjective
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.flow_objective import FlowMatchingObjective
from imlectl.training.imle_objective import CIMLEObjective
from imlectl.training.loop import Objective
from imlectl.training.value_objective import ValueObjective

OBJECTIVES: dict[str, Callable[[nn.Module, WindowTensors, RunConfig, Shard], Objective]] = {
    "imle": lambda model, data, config, shard: CIMLEObjective(model, data, config.imle, config.train.batch_size, shard),
    "diffusion": lambda model, data, config, shard: DiffusionObjective(
        model, data, config.diffusion, config.train.batch_size, shard
    ),
    "cfm": lambda model, data, config, shard: FlowMatchingObjective(
        model, data, config.flow, config.train.batch_size, shard
    ),
    "value": lambda model, data, config, shard: ValueObjective(
        model, data, config.diffusion, config.train.batch_size, shard
    ),
}


def build_objective(
    family: str, model: nn.Module, data: WindowTensors, config: RunConfig, shard: Shard = SINGLE_PROCESS
) -> Objective:
    """The training objective of `family` over `data`; under data parallelism, computing `shard`'s share."""
    if family not in OBJECTIVES:
        raise ConfigError(f"unknown `model` {family!r}; known: {', '.join(OBJECTIVES)}")
    return OBJECTIVES[family](model, data, config, shard)
