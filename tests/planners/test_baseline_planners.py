"""The Diffuser and CFM planners on a hand-made problem: Gaussian data, whose exact denoiser and velocity are known.

For data x1 ~ N(0, s^2 I) (normalised units) the optimal networks have closed forms:
x0-prediction E[x0 | x_t] = sqrt(abar_t) s^2 / (abar_t s^2 + 1 - abar_t) x_t, and on the straight CFM path
x_tau = (1 - tau) z + tau x1 the velocity E[x1 - z | x_tau] = (tau s^2 - (1 - tau)) / ((1 - tau)^2 + tau^2 s^2) x_tau.
"""

import numpy as np
import pytest
import torch
from conftest import TINY
from torch import nn

from imlectl.config import resolve_preset
from imlectl.control.nav_cost import NavCostConfig
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.registry import build_model
from imlectl.models.samplers import DDPMSampler, FlowEulerSampler
from imlectl.planners.base import PlanContext
from imlectl.planners.cfm import CFMPlanner
from imlectl.planners.diffuser import DiffuserPlanner, SamplingPlanner
from imlectl.planners.registry import wrap_model

DATA_STD = 0.3
LOW = np.array([0.0, 0.0, -5.0, -5.0, -1.0, -1.0], np.float32)  # a Maze2D-like normaliser: raw = 2 (x + 1) ...
HIGH = np.array([4.0, 5.0, 5.0, 5.0, 1.0, 1.0], np.float32)
TARGET = torch.tensor([0.6, -0.6])  # the guide pulls every intermediate position here (normalised units)


class GaussianDenoiser(nn.Module):
    """The exact x0-predictor for N(0, s^2 I) data under the sampler's schedule."""

    def __init__(self, alphas_cumprod: torch.Tensor):
        super().__init__()
        self.register_buffer("alphas_cumprod", alphas_cumprod.float())
        self.unused = nn.Parameter(torch.zeros(()))  # planners read the device and dtype off a parameter

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        abar = self.alphas_cumprod[int(t)]
        return abar.sqrt() * DATA_STD**2 / (abar * DATA_STD**2 + 1 - abar) * x


class GaussianVelocity(nn.Module):
    """The exact CFM velocity for N(0, s^2 I) data on the straight path."""

    def __init__(self):
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(()))

    def forward(self, x: torch.Tensor, tau: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        tau, var = float(tau), DATA_STD**2
        return (tau * var - (1 - tau)) / ((1 - tau) ** 2 + tau**2 * var) * x


def _info(family: str, *overrides: str) -> CheckpointInfo:
    preset = "diffuser-maze2d-umaze" if family == "diffusion" else "cfm-maze2d-umaze"
    run = resolve_preset(preset, [*TINY, "diffusion.num_train_steps=32", *overrides])
    return CheckpointInfo(run, family, "maze2d-umaze-v1", 4, 6, 8, LimitsNormalizer(LOW, HIGH), 0, 0, "0" * 64)


def _planner(kind: str, num_candidates: int, ddim_steps: int = 8, **kwargs) -> SamplingPlanner:
    if kind == "cfm":
        return CFMPlanner(GaussianVelocity(), _info("cfm"), num_candidates, **kwargs)
    steps = ddim_steps if kind == "ddim" else 0  # DDPM: all 32
    info = _info("diffusion", f"diffusion.sampler={kind}", f"diffusion.sample_steps={steps}")
    denoiser = GaussianDenoiser(DDPMSampler(32).alphas_cumprod)
    return DiffuserPlanner(denoiser, info, num_candidates, **kwargs)


def _context(batch: int = 2) -> PlanContext:
    rng = np.random.default_rng(0)
    observation = np.concatenate([rng.uniform(1, 3, (batch, 2)), rng.normal(0, 0.5, (batch, 2))], 1)
    goal = np.concatenate([rng.uniform(1, 3, (batch, 2)), np.zeros((batch, 2))], 1)
    return PlanContext(observation.astype(np.float32), goal.astype(np.float32))


def _guide_cost(x: torch.Tensor) -> torch.Tensor:
    """Squared distance of every intermediate position to TARGET: (N, H, D) -> (N,)."""
    return (x[:, 1:-1, :2] - TARGET.to(x.dtype)).square().sum(dim=(1, 2))


@pytest.mark.parametrize("kind", ["ddpm", "ddim", "cfm"])
def test_inpainting_holds_start_and_goal_in_every_candidate(kind: str) -> None:
    ctx = _context()
    plan = _planner(kind, num_candidates=3).plan(ctx, generator=torch.Generator().manual_seed(0))
    assert plan.candidates.shape == (2, 3, 32, 6) and plan.trajectory.shape == (2, 32, 6)
    assert plan.costs.shape == (2, 3) and plan.timings.refine_ms == 0.0 and plan.timings.generate_ms > 0
    np.testing.assert_allclose(plan.candidates[:, :, 0, :4], np.repeat(ctx.observation[:, None], 3, 1), atol=1e-5)
    np.testing.assert_allclose(plan.candidates[:, :, -1, :4], np.repeat(ctx.goal[:, None], 3, 1), atol=1e-5)
    assert np.allclose(plan.costs, 0.0, atol=1e-4)  # nearest to start + goal: every candidate is


@pytest.mark.parametrize("kind", ["ddpm", "cfm"])
def test_same_generator_same_plan(kind: str) -> None:
    planner, ctx = _planner(kind, num_candidates=2), _context()
    a = planner.plan(ctx, generator=torch.Generator().manual_seed(4))
    b = planner.plan(ctx, generator=torch.Generator().manual_seed(4))
    c = planner.plan(ctx, generator=torch.Generator().manual_seed(5))
    assert np.array_equal(a.candidates, b.candidates) and not np.array_equal(a.candidates, c.candidates)


def test_ddim_with_the_exact_denoiser_approaches_the_data_distribution_with_more_steps() -> None:
    spread = []
    for steps in (8, 32):
        plan = _planner("ddim", 512, steps).plan(_context(batch=1), generator=torch.Generator().manual_seed(0))
        normalised = 2 * (plan.candidates[0, :, 1:-1] - LOW) / (HIGH - LOW) - 1
        assert abs(normalised.mean()) < 0.01
        spread.append(normalised.std())
    # The probability-flow ODE's discretisation shrinks the samples: about 0.223 with 8 steps, 0.279 with 32.
    assert spread[0] < spread[1] < DATA_STD and abs(spread[1] - DATA_STD) < 0.1 * DATA_STD


@pytest.mark.parametrize("kind", ["ddpm", "ddim", "cfm"])
def test_guidance_lowers_the_cost_it_follows(kind: str) -> None:
    ctx = _context(batch=1)
    plain = _planner(kind, num_candidates=16).plan(ctx, generator=torch.Generator().manual_seed(1))
    guided_planner = _planner(kind, num_candidates=16, guide=_guide_cost, guide_scale=0.1, guide_steps=2)
    guided = guided_planner.plan(ctx, generator=torch.Generator().manual_seed(1))
    normaliser = LimitsNormalizer(LOW, HIGH)

    def cost(candidates: np.ndarray) -> float:
        return float(_guide_cost(torch.from_numpy(normaliser.normalize(candidates[0]))).mean())

    assert cost(guided.candidates) < 0.5 * cost(plain.candidates)
    assert guided.timings.refine_ms > 0.0
    np.testing.assert_allclose(guided.trajectory[:, 0, :4], ctx.observation, atol=1e-5)  # still inpainted


def test_a_sampler_without_timesteps_and_a_negative_guide_are_refused() -> None:
    with pytest.raises(ValueError, match="call sampler.set_timesteps"):
        CFMPlanner(GaussianVelocity(), _info("cfm"), 4, sampler=FlowEulerSampler())
    with pytest.raises(ValueError, match="guide_steps and guide_scale must be >= 0"):
        _planner("ddim", num_candidates=4, guide_steps=-1)


def test_the_registry_pairs_planners_with_their_families() -> None:
    info = _info("cfm")
    with pytest.raises(ConfigError, match="a cfm checkpoint; planner 'diffuser' needs one of: diffusion"):
        wrap_model("diffuser", build_model(info), info)
    planner = wrap_model("cfm", build_model(info), info, num_candidates=4)
    assert isinstance(planner, CFMPlanner) and planner.num_candidates == 4


def test_cfm_and_its_alias_plan_maze2d_with_the_inpainting_planner() -> None:
    info = _info("cfm")  # a Maze2D checkpoint (no navigation facts): the inpainting planner, whichever name
    assert type(wrap_model("cfm-nav", build_model(info), info, num_candidates=2)) is CFMPlanner
    with pytest.raises(ConfigError, match="not a navigation"):
        wrap_model("cfm", build_model(info), info, cost=NavCostConfig())  # navigation cost weights: refused
