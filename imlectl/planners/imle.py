"""The IMLE planner: K candidates from one forward pass of the cIMLE generator, the cheapest one chosen.

Paper: imle_gmpc.tex section IV-D. For goal-conditioned Maze2D the condition is (start, goal) and the
cost of a candidate is how far its first and last observations are from the start and the goal; with one
candidate (the paper's Maze2D setting) selection is trivial. The network runs as a frozen graph
(imlectl/models/frozen.py; `graph` "eager" runs the module itself, "compiled" torch.compile's graph).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.frozen import network_forward
from imlectl.models.imle import IMLEGenerator
from imlectl.planners.base import Plan, PlanContext, PlanTimings


class IMLEPlanner:
    """Goal-conditioned IMLE planner built from a trained generator and its checkpoint facts."""

    name = "imle"

    def __init__(self, model: IMLEGenerator, info: CheckpointInfo, num_candidates: int, graph: str = "frozen"):
        self.model = model.eval()
        self._forward = network_forward(model, graph)
        self.info = info
        self.num_candidates = num_candidates
        obs = info.observation_dim
        self._obs_norm = info.normalizer.sliced(0, obs)
        self._normalizer = info.normalizer

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    @torch.inference_mode()
    def plan(self, ctx: PlanContext, *, generator: torch.Generator | None = None) -> Plan:
        if ctx.goal is None:
            raise ValueError("the IMLE Maze2D planner needs a goal")
        start = time.perf_counter()
        cond = np.concatenate([self._obs_norm.normalize(ctx.observation), self._obs_norm.normalize(ctx.goal)], 1)
        normalised = self.model.generate(torch.from_numpy(cond), self.num_candidates, generator, self._forward)
        candidates = self._normalizer.unnormalize(normalised.float().cpu().numpy())
        generated = time.perf_counter()
        obs = self.info.observation_dim
        first_gap = np.linalg.norm(candidates[:, :, 0, :obs] - ctx.observation[:, None], axis=-1)
        last_gap = np.linalg.norm(candidates[:, :, -1, :obs] - ctx.goal[:, None], axis=-1)
        costs = first_gap + last_gap
        best = costs.argmin(axis=1)
        trajectory = candidates[np.arange(len(best)), best]
        done = time.perf_counter()
        timings = PlanTimings((generated - start) * 1e3, 0.0, (done - generated) * 1e3)
        return Plan(trajectory, candidates, costs, timings)
