"""Training objectives by model family; the networks themselves come from `imlectl.models.registry`."""

from __future__ import annotations

from collections.abc import Callable

from torch import nn

from imlectl.config import RunConfig
from imlectl.errors import ConfigError
from imlectl.training.data import WindowTensors
from imlectl.training.diffusion_objective import DiffusionObjective
from imlectl.training.flow_objective import FlowMatchingObjective
from imlectl.training.imle_objective import CIMLEObjective
from imlectl.training.loop import Objective
from imlectl.training.value_objective import ValueObjective

OBJECTIVES: dict[str, Callable[[nn.Module, WindowTensors, RunConfig], Objective]] = {
    "imle": lambda model, data, config: CIMLEObjective(model, data, config.imle, config.train.batch_size),
    "diffusion": lambda model, data, config: DiffusionObjective(model, data, config.diffusion, config.train.batch_size),
    "cfm": lambda model, data, config: FlowMatchingObjective(model, data, config.flow, config.train.batch_size),
    "value": lambda model, data, config: ValueObjective(model, data, config.diffusion, config.train.batch_size),
}


def build_objective(family: str, model: nn.Module, data: WindowTensors, config: RunConfig) -> Objective:
    """The training objective of `family` over `data`."""
    if family not in OBJECTIVES:
        raise ConfigError(f"unknown --model {family!r}; known: {', '.join(OBJECTIVES)}")
    return OBJECTIVES[family](model, data, config)
