"""Gaussian MPPI (Williams et al. 2016) in the shape of pytorch_mppi 0.8 (UM-ARM-Lab), and the `mppi` planner.

The controller is shaped by callables, as in pytorch_mppi's `MPPI(dynamics, running_cost, ...)`:
`dynamics(state (..., K, nx), action (..., K, nu)) -> (..., K, nx)` and
`cost(states (..., K, T, nx), actions (..., K, T, nu)) -> (..., K)`. Symbols: K samples, T horizon, nx state
dim, nu action dim; `...` any leading batch dims (B problems, or B x P proposals in imle-mppi).
One update: perturb the nominal action sequence with Gaussian noise (K samples, the nominal itself kept as
sample 0), roll out, weight by `softmax(-(c - min c) / lambda)`, and return the weighted mean of the samples.
The noise is independent per step, or (`noise_knots` n >= 2) drawn at n evenly spaced knots and linearly
interpolated in between: low-frequency perturbations, which keep a smooth nominal smooth (imle-mppi).

MPPI over P proposals (imle-mppi, cobl-mppi, cfm-mppi; `refine_proposals`), by `MPPIConfig.proposals`:
`per-proposal` (ours, the default) perturbs each proposal K times, weights each by its own softmax and keeps the
cheapest refined proposal; `joint` takes one softmax over all P x K samples and returns their weighted mean;
`best` keeps the cheapest proposal only and runs MPPI from it (K samples), the paper's Table V reading of
"warm-starting MPPI" with a generator.

Deviations from pytorch_mppi: no hidden state (the nominal comes in, the result goes out; the warm start of
the `mppi` planner is `PlanContext.previous`, shifted, or else the straight line to the goal), batched over
leading dims, actions bounded by norm (not per component), and the cost sees whole rollouts at once
(pytorch_mppi sums a running cost step by step).
The `mppi` planner: 64 samples, temperature 0.5 (paper appendix planning table), noise std 0.5 m/s (ours).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import torch

from imlectl.control.nav_cost import NavCostConfig, NavScene, nav_cost, rollout
from imlectl.planners.base import Plan, PlanTimings
from imlectl.planners.mppi_config import MPPIConfig
from imlectl.planners.nav_base import (
    MAX_SPEED_MPS,
    NavigationPlanner,
    NavPlanContext,
    shifted_controls,
    straight_controls,
)
from imlectl.planners.nav_tensors import cost_scene, nav_trajectories

Dynamics = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]  # ((..., K, nx), (..., K, nu)) -> (..., K, nx)
Cost = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]  # ((..., K, T, nx), (..., K, T, nu)) -> (..., K)
# standard normal draws of a shape: torch.randn on a generator (`torch_noise`), or draws given as an input of the
# exported navigation plan (imlectl/export/onnx_nav.py); one call per MPPI iteration
NoiseSource = Callable[[tuple[int, ...], torch.dtype], torch.Tensor]


@dataclass(frozen=True)
class MPPIResult:
    """One MPPI update's outcome and its diagnostics (pytorch_mppi keeps these as attributes)."""

    actions: torch.Tensor  # (..., T, nu) weighted mean of the samples
    samples: torch.Tensor  # (..., K, T, nu)
    states: torch.Tensor  # (..., K, T, nx) rollouts of the samples
    costs: torch.Tensor  # (..., K)
    weights: torch.Tensor  # (..., K), sum to 1


def rollout_states(dynamics: Dynamics, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """States x_1..x_T of every sample: state (..., nx), actions (..., K, T, nu) -> (..., K, T, nx).

    The single integrator's closed-form rollout replaces the T steps.
    """
    if isinstance(dynamics, SingleIntegrator):
        return dynamics.rollout(state, actions)
    x = state[..., None, :].expand(*actions.shape[:-2], state.shape[-1])
    out = []
    for t in range(actions.shape[-2]):
        x = dynamics(x, actions[..., t, :])
        out.append(x)
    return torch.stack(out, dim=-2)


@cache
def knot_weights(steps: int, knots: int) -> torch.Tensor:
    """(steps, knots) weights of linear interpolation between knots at steps 0 and steps - 1, evenly spaced.

    Cached; a graph export traces it with fake tensors, so the exporter clears the cache after it
    (imlectl/export/onnx_nav.py)."""
    where = torch.linspace(0, knots - 1, steps, dtype=torch.float64)
    left = where.floor().clamp(max=knots - 2).long()
    frac = where - left
    weights = torch.zeros(steps, knots, dtype=torch.float64)
    weights[torch.arange(steps), left] = 1 - frac
    weights[torch.arange(steps), left + 1] = frac
    return weights


def torch_noise(generator: torch.Generator | None = None) -> NoiseSource:
    """MPPI's standard normal draws from torch.randn on `generator` (None: torch's default one)."""

    def draw(shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        return torch.randn(shape, generator=generator, dtype=dtype)

    return draw


def perturbation_noise(shape: tuple[int, ...], knots: int, noise: NoiseSource, dtype: torch.dtype) -> torch.Tensor:
    """Standard normal noise of `shape` (..., T, nu): independent per step (knots 0), or linear between knots;
    `noise` draws the per-step or knot values, (..., T, nu) or (..., knots, nu)."""
    if not knots:
        return noise(shape, dtype)
    coarse = noise((*shape[:-2], knots, shape[-1]), dtype)
    return knot_weights(shape[-2], knots).to(dtype) @ coarse


def mppi_weights(costs: torch.Tensor, temperature: float, joint: bool = False) -> torch.Tensor:
    """softmax(-(c - min c) / lambda) over the last dim: (..., K) -> (..., K); `joint`: over the last two dims
    at once, (..., P, K) -> (..., P, K) summing to 1 over P x K."""
    if joint:
        return mppi_weights(costs.flatten(-2), temperature).view_as(costs)
    return torch.softmax(-(costs - costs.amin(-1, keepdim=True)) / temperature, dim=-1)


def bound_norm(actions: torch.Tensor, max_norm: float | None) -> torch.Tensor:
    """Scale each action (last dim) back to at most `max_norm`."""
    if max_norm is None:
        return actions
    norm = (actions * actions).sum(-1, keepdim=True).clamp_min(1e-24).sqrt()  # faster than linalg.norm on CPU
    return actions * (max_norm / norm).clamp(max=1.0)


def mppi_update(
    nominal: torch.Tensor,
    state: torch.Tensor,
    dynamics: Dynamics,
    cost: Cost,
    config: MPPIConfig,
    noise: NoiseSource | None = None,
    joint: bool = False,
) -> MPPIResult:
    """`config.iterations` MPPI updates of nominal (..., T, nu) from state (..., nx), the perturbations drawn by
    `noise` (None: torch.randn on torch's default generator).

    joint: the nominals of the last leading dim (..., P, T, nu) share one softmax over their P x K samples, and
    each gets the same result, the weighted mean of them all (the next iteration perturbs it P x K times).
    """
    result = None
    draw = noise or torch_noise()
    for _ in range(config.iterations):
        shape = (*nominal.shape[:-2], config.num_samples, *nominal.shape[-2:])
        perturbation = config.noise_sigma * perturbation_noise(shape, config.noise_knots, draw, nominal.dtype)
        if config.keep_nominal:
            perturbation[..., 0, :, :] = 0.0
        samples = bound_norm(nominal[..., None, :, :] + perturbation, config.max_action_norm)
        states = rollout_states(dynamics, state, samples)
        costs = cost(states, samples)
        weights = mppi_weights(costs, config.temperature, joint)
        actions = (weights[..., None, None] * samples).sum(-3)
        if joint:
            actions = actions.sum(-3, keepdim=True).expand_as(nominal)
        result = MPPIResult(actions, samples, states, costs, weights)
        nominal = actions
    assert result is not None
    return result


@dataclass(frozen=True)
class RefinedProposals:
    """The outcome of MPPI over P proposals (`refine_proposals`)."""

    actions: torch.Tensor  # (B, T, nu) the plan
    candidates: torch.Tensor  # (B, P, T, nu) the refined proposals (per-proposal) or the proposals (joint, best)
    costs: torch.Tensor  # (B, P) of the candidates


def refine_proposals(
    proposals: torch.Tensor,
    state: torch.Tensor,
    dynamics: Dynamics,
    cost: Cost,
    config: MPPIConfig,
    noise: NoiseSource | None = None,
) -> RefinedProposals:
    """MPPI over proposals (B, P, T, nu) from state (B, nx) by `config.proposals` (module docstring), the
    perturbations drawn by `noise` (as in `mppi_update`)."""
    rows = torch.arange(proposals.shape[0])

    def scored(actions: torch.Tensor) -> torch.Tensor:  # (B, P, T, nu) -> (B, P)
        return cost(rollout_states(dynamics, state, actions), actions)

    if config.proposals == "best":
        costs = scored(proposals)
        best = proposals[rows, costs.argmin(dim=1)]
        result = mppi_update(best, state, dynamics, cost, config, noise)
        return RefinedProposals(result.actions, proposals, costs)
    starts = state[:, None].expand(-1, proposals.shape[1], -1)
    joint = config.proposals == "joint"
    refined = mppi_update(proposals, starts, dynamics, cost, config, noise, joint=joint).actions
    if joint:
        return RefinedProposals(refined[:, 0], proposals, scored(proposals))
    costs = scored(refined)
    return RefinedProposals(refined[rows, costs.argmin(dim=1)], refined, costs)


class SingleIntegrator:
    """p' = u: x_{t+1} = x_t + dt u_t, with nx = nu = 2; a Dynamics with a closed-form rollout."""

    def __init__(self, dt: float):
        self.dt = dt

    def __call__(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return state + self.dt * action

    def rollout(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """x_1..x_T = x_0 + dt cumsum(u): state (..., nx), actions (..., K, T, nu) -> (..., K, T, nx)."""
        return rollout(state[..., None, :], actions, self.dt)


def single_integrator(dt: float) -> SingleIntegrator:
    """The single integrator at time step `dt` (s)."""
    return SingleIntegrator(dt)


def nav_cost_fn(scene: NavScene, config: NavCostConfig, total: Callable[..., torch.Tensor] = nav_cost) -> Cost:
    """The navigation cost as an MPPI cost: actions (B, ..., K, T, 2) -> (B, ..., K) (states are recomputed).

    `total` computes it: nav_cost, or a compiled nav_cost (imlectl/models/frozen.py `compiled_function`).
    """

    def cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        batch = actions.shape[0]
        flat = actions.reshape(batch, -1, *actions.shape[-2:])
        return total(flat, scene, config).view(actions.shape[:-2])

    return cost


def gaussian_mppi() -> MPPIConfig:
    """The mppi planner's settings: MPPIConfig's defaults, actions bounded at the robot's top speed."""
    return MPPIConfig(max_action_norm=MAX_SPEED_MPS)


class MPPIPlanner(NavigationPlanner):
    """Gaussian MPPI around the shifted previous plan, or else the straight line to the goal."""

    name = "mppi"

    def __init__(
        self,
        mppi: MPPIConfig | None = None,
        cost: NavCostConfig | None = None,
        num_candidates: int | None = None,
    ):
        base = mppi or gaussian_mppi()
        self.mppi: MPPIConfig = base if num_candidates is None else replace(base, num_samples=num_candidates)
        self.cost = cost or NavCostConfig()

    @property
    def num_candidates(self) -> int:  # type: ignore[override]
        """Its K: the perturbed samples per plan."""
        return self.mppi.num_samples

    @torch.inference_mode()
    def plan(self, ctx: NavPlanContext, *, generator: torch.Generator | None = None) -> Plan:
        start = time.perf_counter()
        if ctx.previous is not None:
            nominal = shifted_controls(ctx.previous, ctx.previous_shift_s, ctx.dt_s, ctx.horizon)
        else:
            nominal = straight_controls(ctx)
        nominal_t = torch.as_tensor(np.ascontiguousarray(nominal), dtype=torch.float32)
        scene = cost_scene(ctx)
        generated = time.perf_counter()
        result = mppi_update(
            nominal_t,
            scene.position,
            single_integrator(ctx.dt_s),
            nav_cost_fn(scene, self.cost),
            self.mppi,
            torch_noise(generator),
        )
        refined = time.perf_counter()
        chosen = nav_trajectories(scene.position, result.actions[:, None], ctx.dt_s)[:, 0]
        candidates = nav_trajectories(scene.position, result.samples, ctx.dt_s)
        done = time.perf_counter()
        timings = PlanTimings((generated - start) * 1e3, (refined - generated) * 1e3, (done - refined) * 1e3)
        return Plan(chosen.numpy(), candidates.numpy(), result.costs.numpy(), timings)
