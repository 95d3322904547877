"""The generator planners' core (imlectl/planners/generator.py) through minimal hook implementations."""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from imlectl.planners.base import PlanContext
from imlectl.planners.generator import GeneratorPlanner, Refined, Sampled, cheapest

B, K, H, D = 3, 5, 4, 2


class ToyPlanner(GeneratorPlanner[PlanContext]):
    """Gaussian candidates around the observation, scored by how far their last row is from the goal."""

    name = "toy"

    def __init__(self, guided: bool = False):
        super().__init__(nn.Linear(1, 1), None, K)  # type: ignore[arg-type]  # no checkpoint facts needed
        self.guided = guided
        self.guide_ms = 0.0  # what the last sample reported as guidance

    def condition(self, ctx: PlanContext) -> torch.Tensor:
        return torch.from_numpy(ctx.observation)

    def sample(self, ctx: PlanContext, generator: torch.Generator | None) -> Sampled:
        noise = torch.randn((B, K, H, D), generator=generator)
        begin = time.perf_counter()
        if self.guided:
            time.sleep(0.002)  # guidance
        self.guide_ms = (time.perf_counter() - begin) * 1e3
        return Sampled(self.condition(ctx)[:, None, None] + noise, self.guide_ms if self.guided else 0.0)

    def score(self, candidates: torch.Tensor, ctx: PlanContext) -> torch.Tensor:
        assert ctx.goal is not None
        return (candidates[:, :, -1] - torch.from_numpy(ctx.goal)[:, None]).norm(dim=-1)


class ToyRefiner(ToyPlanner):
    """Refines by halving every candidate; the plan is their mean, not one of them."""

    def refine(self, candidates: torch.Tensor, ctx: PlanContext, *, generator: torch.Generator | None) -> Refined:
        time.sleep(0.002)
        refined = candidates / 2
        return Refined(refined, self.score(refined, ctx), refined.mean(dim=1))


def _context() -> PlanContext:
    rng = np.random.default_rng(0)
    return PlanContext(rng.normal(size=(B, D)).astype(np.float32), rng.normal(size=(B, D)).astype(np.float32))


def test_the_cheapest_candidate_is_chosen_and_the_phases_timed() -> None:
    ctx = _context()
    plan = ToyPlanner().plan(ctx, generator=torch.Generator().manual_seed(0))
    assert isinstance(plan.trajectory, np.ndarray) and isinstance(plan.costs, np.ndarray)
    assert plan.candidates.shape == (B, K, H, D) and plan.costs.shape == (B, K) and plan.trajectory.shape == (B, H, D)
    for b in range(B):
        np.testing.assert_array_equal(plan.trajectory[b], plan.candidates[b, plan.costs[b].argmin()])
    np.testing.assert_allclose(plan.costs, np.linalg.norm(plan.candidates[:, :, -1] - ctx.goal[:, None], axis=-1))
    assert plan.timings.generate_ms > 0 and plan.timings.refine_ms == 0.0 and plan.timings.select_ms > 0
    again = ToyPlanner().plan(ctx, generator=torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(plan.candidates, again.candidates)  # every draw from the generator given


def test_guidance_inside_the_sampler_is_reported_as_refine_time() -> None:
    planner = ToyPlanner(guided=True)
    plan = planner.plan(_context(), generator=torch.Generator().manual_seed(0))
    assert plan.timings.refine_ms == planner.guide_ms >= 2.0
    assert plan.timings.generate_ms > 0  # the sampling around the guidance, less the guidance


def test_refine_replaces_scoring_and_times_its_phase() -> None:
    ctx = _context()
    plain = ToyPlanner().plan(ctx, generator=torch.Generator().manual_seed(1))
    refined = ToyRefiner().plan(ctx, generator=torch.Generator().manual_seed(1))
    np.testing.assert_allclose(refined.candidates, plain.candidates / 2)
    np.testing.assert_allclose(refined.trajectory, refined.candidates.mean(axis=1), rtol=1e-6)
    assert refined.timings.refine_ms >= 2.0


def test_cheapest_takes_numpy_and_torch() -> None:
    candidates = np.arange(2 * 3 * 2, dtype=np.float32).reshape(2, 3, 2)
    costs = np.array([[3.0, 1.0, 2.0], [0.0, 5.0, 4.0]])
    np.testing.assert_array_equal(cheapest(candidates, costs), candidates[[0, 1], [1, 0]])
    torch.testing.assert_close(
        cheapest(torch.from_numpy(candidates), torch.from_numpy(costs)), torch.from_numpy(candidates[[0, 1], [1, 0]])
    )


def test_the_hooks_run_without_autograd() -> None:
    seen = {}

    class Recording(ToyPlanner):
        def score(self, candidates: torch.Tensor, ctx: PlanContext) -> torch.Tensor:
            seen["inference"] = torch.is_inference_mode_enabled()
            return super().score(candidates, ctx)

    Recording().plan(_context())
    assert seen["inference"]
