"""The IMLE planner: K candidates from one forward pass of the cIMLE generator, the cheapest one chosen.

Paper: imle_gmpc.tex section IV-D. For goal-conditioned Maze2D the condition is (start, goal) and the
cost of a candidate is how far its first and last observations are from the start and the goal; with one
candidate (the paper's Maze2D setting) selection is trivial. The network runs as the eager module or, with
`graph` "compiled", as torch.compile's graph with its weights frozen in (imlectl/models/frozen.py). The
skeleton (timings, the cheapest candidate) is the core's (imlectl/planners/generator.py); this module is its
hooks.
"""

from __future__ import annotations

import numpy as np
import torch

from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.imle import IMLEGenerator
from imlectl.planners.base import PlanContext
from imlectl.planners.generator import GeneratorPlanner, Sampled


def endpoint_costs(candidates: np.ndarray, ctx: PlanContext, observation_dim: int) -> np.ndarray:
    """How far each candidate's first and last observations are from the start and the goal (raw units):
    candidates (B, K, H, D) -> (B, K). The Maze2D planners' selection cost."""
    assert ctx.goal is not None
    first_gap = np.linalg.norm(candidates[:, :, 0, :observation_dim] - ctx.observation[:, None], axis=-1)
    last_gap = np.linalg.norm(candidates[:, :, -1, :observation_dim] - ctx.goal[:, None], axis=-1)
    return first_gap + last_gap


class IMLEPlanner(GeneratorPlanner[PlanContext]):
    """Goal-conditioned IMLE planner built from a trained generator and its checkpoint facts."""

    name = "imle"

    def __init__(self, model: IMLEGenerator, info: CheckpointInfo, num_candidates: int, graph: str = "eager"):
        super().__init__(model, info, num_candidates, graph)
        self._obs_norm = info.normalizer.sliced(0, info.observation_dim)
        self._normalizer = info.normalizer

    def condition(self, ctx: PlanContext) -> torch.Tensor:
        """(start, goal), normalised: (B, 2 O)."""
        if ctx.goal is None:
            raise ValueError("the IMLE Maze2D planner needs a goal")
        return torch.from_numpy(
            np.concatenate([self._obs_norm.normalize(ctx.observation), self._obs_norm.normalize(ctx.goal)], 1)
        )

    def sample(self, ctx: PlanContext, generator: torch.Generator | None) -> Sampled:
        """Raw-unit candidates (B, K, H, D), numpy."""
        return Sampled(self._normalizer.unnormalize(self.generate(ctx, generator).float().cpu().numpy()))

    def score(self, candidates: np.ndarray, ctx: PlanContext) -> np.ndarray:
        return endpoint_costs(candidates, ctx, self.info.observation_dim)
