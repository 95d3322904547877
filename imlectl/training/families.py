"""Training objectives by model family (`Family.objective`); the networks come from `imlectl.models.registry`."""

from __future__ import annotations

from torch import nn

from imlectl.config import RunConfig
from imlectl.families import family_spec, resolve
from imlectl.training.data import WindowTensors
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.loop import Objective


def build_objective(
    family: str, model: nn.Module, data: WindowTensors, config: RunConfig, shard: Shard = SINGLE_PROCESS
) -> Objective:
    """The training objective of `family` over `data`; under data parallelism, computing `shard`'s share.

    The objective class is the family spec's (a path under imlectl.training), built from the config section
    it reads (`Family.config_section`) and the mini-batch size.
    """
    spec = family_spec(family)
    objective = resolve(spec.objective, "imlectl.training")
    return objective(model, data, getattr(config, spec.config_section), config.train.batch_size, shard)
