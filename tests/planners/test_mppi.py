"""MPPI on a problem whose answer is known: a seeded 2-D single integrator with a quadratic cost (pytorch_mppi's
test style). The optimum drives the state to the target; MPPI's cost must go down towards it."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from imlectl.errors import ConfigError
from imlectl.planners.mppi import (
    MPPIConfig,
    mppi_update,
    mppi_weights,
    perturbation_noise,
    rollout_states,
    single_integrator,
    torch_noise,
)

DT = 0.5
HORIZON = 10
TARGET = torch.tensor([2.0, -1.0])


def quadratic_cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """sum_t ||x_t - target||^2 + 0.01 ||u_t||^2: (..., K, T, 2) -> (..., K)."""
    return (states - TARGET).square().sum((-2, -1)) + 0.01 * actions.square().sum((-2, -1))


def _make(**overrides: object) -> MPPIConfig:
    return replace(MPPIConfig(num_samples=256, temperature=0.5, noise_sigma=0.5, iterations=1), **overrides)


def _run(config: MPPIConfig, seed: int = 0, nominal: torch.Tensor | None = None):
    state = torch.zeros(2)
    nominal = torch.zeros(HORIZON, 2) if nominal is None else nominal
    generator = torch.Generator().manual_seed(seed)
    return mppi_update(nominal, state, single_integrator(DT), quadratic_cost, config, torch_noise(generator))


def _cost_of(actions: torch.Tensor) -> float:
    states = rollout_states(single_integrator(DT), torch.zeros(2), actions[None])
    return float(quadratic_cost(states, actions[None]))


def test_shapes_weights_and_nominal_sample() -> None:
    result = _run(_make())
    assert result.actions.shape == (HORIZON, 2)
    assert result.samples.shape == (256, HORIZON, 2) and result.states.shape == (256, HORIZON, 2)
    assert result.costs.shape == result.weights.shape == (256,)
    assert torch.isclose(result.weights.sum(), torch.tensor(1.0))
    assert (result.weights >= 0).all()
    assert torch.equal(result.samples[0], torch.zeros(HORIZON, 2))  # the nominal itself is kept
    # the states are the single-integrator rollout of the samples
    torch.testing.assert_close(result.states, DT * result.samples.cumsum(-2))


def test_cost_goes_down_towards_the_known_optimum() -> None:
    start = _cost_of(torch.zeros(HORIZON, 2))
    one = _run(_make())
    many = _run(_make(iterations=30))
    assert _cost_of(one.actions) < start
    assert _cost_of(many.actions) < _cost_of(one.actions)
    # the optimum reaches the target quickly and stays there: the final state is close to it
    final = DT * many.actions.sum(0)
    assert torch.linalg.norm(final - TARGET) < 0.15


def test_deterministic_under_a_seed() -> None:
    a, b, c = _run(_make(), seed=3), _run(_make(), seed=3), _run(_make(), seed=4)
    assert torch.equal(a.actions, b.actions) and torch.equal(a.samples, b.samples)
    assert not torch.equal(a.actions, c.actions)


def test_action_bound_and_batched_leading_dims() -> None:
    bounded = _run(_make(max_action_norm=0.3, noise_sigma=2.0))
    assert bounded.samples.norm(dim=-1).max() <= 0.3 + 1e-5
    nominal = torch.zeros(3, 4, HORIZON, 2)  # leading dims (B, P)
    state = torch.zeros(3, 4, 2)
    result = mppi_update(nominal, state, single_integrator(DT), quadratic_cost, _make(num_samples=8))
    assert result.actions.shape == (3, 4, HORIZON, 2) and result.costs.shape == (3, 4, 8)
    torch.testing.assert_close(result.weights.sum(-1), torch.ones(3, 4))


def test_weights_follow_the_softmax_of_costs() -> None:
    costs = torch.tensor([1.0, 2.0, 3.0])
    expected = torch.exp(-(costs - 1.0) / 0.5)
    torch.testing.assert_close(mppi_weights(costs, 0.5), expected / expected.sum())


def test_bad_config() -> None:
    with pytest.raises(ConfigError):
        MPPIConfig(temperature=0.0)
    with pytest.raises(ConfigError):
        MPPIConfig(num_samples=0)
    with pytest.raises(ConfigError, match="noise_knots"):
        MPPIConfig(noise_knots=1)


def test_knot_noise_is_linear_between_its_knots() -> None:
    generator = torch.Generator().manual_seed(0)
    # knots at steps 0, 4, 8, 12, 16, 20
    noise = perturbation_noise((5, 7, 21, 2), 6, torch_noise(generator), torch.float32)
    coarse = torch.randn((5, 7, 6, 2), generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(noise[..., ::4, :], coarse)
    second_difference = noise[..., 2:, :] - 2 * noise[..., 1:-1, :] + noise[..., :-2, :]
    between = [t for t in range(1, 20) if t % 4]  # the kinks are at the inner knots only
    assert second_difference[..., [t - 1 for t in between], :].abs().max() < 1e-5
    assert second_difference[..., 3, :].abs().max() > 1e-2  # step 4, a knot


def test_knot_noise_keeps_a_smooth_nominal_smoother_than_white_noise() -> None:
    white, knots = _run(_make(noise_sigma=0.3)), _run(_make(noise_sigma=0.3, noise_knots=4))

    def jerk(samples: torch.Tensor) -> float:
        return float((samples[..., 2:, :] - 2 * samples[..., 1:-1, :] + samples[..., :-2, :]).norm(dim=-1).mean())

    assert jerk(knots.samples) < 0.25 * jerk(white.samples)


def test_closed_form_single_integrator_rollout_equals_stepping() -> None:
    dynamics = single_integrator(DT)
    state, actions = torch.randn(3, 2), torch.randn(3, 5, HORIZON, 2)
    stepped, x = [], state[:, None].expand(3, 5, 2)
    for t in range(HORIZON):
        x = dynamics(x, actions[:, :, t])
        stepped.append(x)
    assert torch.allclose(rollout_states(dynamics, state, actions), torch.stack(stepped, dim=-2), atol=1e-5)
