"""The generator planners' one core: K candidates sampled, optionally refined, scored, the cheapest chosen.

After pytorch_mppi's small core with named hooks: `GeneratorPlanner.plan` owns the skeleton every planner
around a trained network repeats (time the phases, sample, refine, score, pick the cheapest, build the `Plan`),
and a planner is the hooks it implements:

- `condition(ctx)`: the network's condition for the context's B problems (normalised);
- `sample(ctx, generator) -> Sampled`: K candidates per problem, in whatever form `score` and `refine` read
  (raw trajectories, normalised samples, world-frame controls); `generate(ctx, generator)` is the IMLE
  generator's one forward pass from `condition(ctx)`, which the IMLE planners' `sample` wraps, and iterative
  samplers (Diffuser, CFM, CoBL) loop their network instead;
- `score(candidates, ctx)`: their costs (B, K), lower is better;
- `trajectories(candidates, ctx)`: the candidates as the plan's rows (B, K, H, D) in raw units (default: as
  they are);
- `refine(candidates, ctx, generator=)`, where needed (MPPI): the refined candidates, their costs and the plan
  itself (`Refined`), in place of `score` and the cheapest; None (the default) skips the phase.

Timings (`PlanTimings`): generate = `sample` less the guidance time it reports (`Sampled.refine_ms`); refine =
that guidance plus `refine`; select = scoring, converting and choosing. Arrays may be numpy or torch (CPU); the
plan is numpy. The hooks run under `grad_mode` (torch.inference_mode; the guided samplers, whose guidance takes
gradients, no_grad). The ONNX Runtime planner (imlectl/planners/onnx_runtime.py) is not built on this core:
this module imports torch, and that planner must run without it.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar

import numpy as np
import torch
from torch import nn

from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.frozen import network_forward
from imlectl.planners.base import Plan, PlanContext, PlanTimings

Array = np.ndarray | torch.Tensor  # a planner's candidates and costs: numpy or torch on the CPU
Context = TypeVar("Context", bound=PlanContext)  # the contexts a planner plans (navigation: NavPlanContext)


class Sampled(NamedTuple):
    """What `sample` returns: the candidates and the time it spent guiding them."""

    candidates: Any  # (B, K, ...) in the form the planner's `score` / `refine` / `trajectories` read
    refine_ms: float = 0.0  # guidance inside the sampler, reported as refine time (0 for IMLE)


@dataclass(frozen=True)
class Refined:
    """What `refine` returns: the refined candidates, their costs, and the plan (not always one of them)."""

    candidates: Any  # (B, K, ...) as the sampled ones
    costs: Array  # (B, K) lower is better
    chosen: Any  # (B, ...) the plan, in the candidates' form


def cheapest(candidates: Array, costs: Array) -> Array:
    """The lowest-cost candidate of each problem: candidates (B, K, ...), costs (B, K) -> (B, ...)."""
    if isinstance(costs, torch.Tensor):
        best = costs.argmin(dim=1)
        return candidates[torch.arange(best.shape[0]), best]  # shape, not len(): a dynamic batch axis when exported
    best = costs.argmin(axis=1)
    return candidates[np.arange(len(best)), best]


def _numpy(array: Array) -> np.ndarray:
    return array.numpy() if isinstance(array, torch.Tensor) else array


class GeneratorPlanner(ABC, Generic[Context]):
    """A planner around a trained network: the skeleton of `plan`, run through the hooks of the subclass.

    `__init__` keeps the network (in eval mode), the checkpoint facts and K; with `graph` it also builds the
    network's inference forward (imlectl/models/frozen.py), which `generate` runs.
    """

    name: str
    num_candidates: int  # K, candidates per planning problem
    grad_mode: ClassVar[Callable[[], AbstractContextManager[Any]]] = torch.inference_mode

    def __init__(self, model: nn.Module, info: CheckpointInfo, num_candidates: int, graph: str | None = None):
        self.model = model.eval()
        if graph is not None:
            self._forward = network_forward(model, graph)
        self.info = info
        self.num_candidates = num_candidates

    def reset(self) -> None:
        """Stateless: the warm start comes in the context."""

    # the hooks

    @abstractmethod
    def condition(self, ctx: Context) -> torch.Tensor:
        """The network's condition (B, C) for the context's problems."""

    @abstractmethod
    def sample(self, ctx: Context, generator: torch.Generator | None) -> Sampled:
        """K candidates per problem (B, K, ...), drawing from `generator`."""

    @abstractmethod
    def score(self, candidates: Any, ctx: Context) -> Array:
        """The candidates' costs (B, K), lower is better."""

    def refine(self, candidates: Any, ctx: Context, *, generator: torch.Generator | None) -> Refined | None:
        """The refined candidates with their costs and the plan; None: no refinement (score picks)."""
        return None

    def trajectories(self, candidates: Any, ctx: Context) -> Array:
        """Candidates (B, K, ...) as plan rows (B, K, H, D) in raw units."""
        return candidates

    # the skeleton

    def generate(self, ctx: Context, generator: torch.Generator | None) -> torch.Tensor:
        """The IMLE generator's K candidates (B, K, H, D) from `condition(ctx)`, normalised, in one forward pass."""
        return self.model.generate(self.condition(ctx), self.num_candidates, generator, self._forward)

    def plan(self, ctx: Context, *, generator: torch.Generator | None = None) -> Plan:
        """Sample, refine (where the planner does), score and choose; the phases timed."""
        with self.grad_mode():
            start = time.perf_counter()
            sampled = self.sample(ctx, generator)
            generated = time.perf_counter()
            refined = self.refine(sampled.candidates, ctx, generator=generator)
            if refined is None:
                selecting = generated
                costs = self.score(sampled.candidates, ctx)
                candidates = self.trajectories(sampled.candidates, ctx)
                trajectory = cheapest(candidates, costs)
            else:
                selecting = time.perf_counter()
                costs = refined.costs
                trajectory = self.trajectories(refined.chosen[:, None], ctx)[:, 0]
                candidates = self.trajectories(refined.candidates, ctx)
            done = time.perf_counter()
            generate_ms = (generated - start) * 1e3 - sampled.refine_ms
            refine_ms = (selecting - generated) * 1e3 + sampled.refine_ms
            timings = PlanTimings(generate_ms, refine_ms, (done - selecting) * 1e3)
            return Plan(_numpy(trajectory), _numpy(candidates), _numpy(costs), timings)
