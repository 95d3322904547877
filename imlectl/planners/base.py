"""The planner protocol shared by open-loop, receding-horizon and closed-loop evaluation.

Shapes: B = batch of planning problems, K = candidates per problem, H = horizon, D = transition dim
(observation then action), O = observation dim.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:  # torch only for the hint: the ONNX Runtime planner imports this module without torch
    import torch


@dataclass(frozen=True)
class PlanTimings:
    """Wall-clock milliseconds of one plan, split by phase."""

    generate_ms: float  # sampling candidates (the generator's forward pass)
    refine_ms: float  # guidance or MPPI refinement (0 for plain IMLE)
    select_ms: float  # scoring and picking a candidate

    @property
    def total_ms(self) -> float:
        return self.generate_ms + self.refine_ms + self.select_ms


@dataclass(frozen=True)
class PlanContext:
    """What a planner sees: the current observation, the goal, and the previous plan (a warm start)."""

    observation: np.ndarray  # (B, O)
    goal: np.ndarray | None = None  # (B, O) goal observation, for goal-conditioned tasks
    previous: Plan | None = None


@dataclass(frozen=True)
class Plan:
    """A planner's answer, in the data's raw units."""

    trajectory: np.ndarray  # (B, H, D) the chosen candidate
    candidates: np.ndarray  # (B, K, H, D) all candidates
    costs: np.ndarray  # (B, K) lower is better
    timings: PlanTimings


class Planner(Protocol):
    """Anything that answers `plan`."""

    name: str
    num_candidates: int  # K, candidates per planning problem

    def plan(self, ctx: PlanContext, *, generator: torch.Generator | None = None) -> Plan: ...

    def reset(self) -> None: ...
