"""MPPI over proposals (`MPPIConfig.proposals`): per-proposal, joint and best on hand-made costs whose answers are
worked out by hand. Two proposals of one step (T = 1, dt = 1) from the origin: A = (1, 0) and B = (-1, 0)."""

from __future__ import annotations

import math

import pytest
import torch

from imlectl.errors import ConfigError
from imlectl.planners.mppi import mppi_weights, refine_proposals, single_integrator, torch_noise
from imlectl.planners.mppi_config import MPPIConfig, mppi_config

A, B = (1.0, 0.0), (-1.0, 0.0)
PROPOSALS = torch.tensor([[[A], [B]]])  # (B 1, P 2, T 1, 2)
ORIGIN = torch.zeros(1, 2)


def obstacle_cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """(x - 1)^2 / 4 on the final x, plus 100 within 0.5 m of a pedestrian standing at the origin: A costs 0,
    B costs 1, and their midpoint collides."""
    final = states[..., -1, :]
    return (final[..., 0] - 1.0).square() / 4 + 100.0 * (final.norm(dim=-1) < 0.5)


def cliff_cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """1 around A; around B 0, except at B's exact controls, 2: B ranks last as proposed, first once perturbed."""
    off_b = (actions[..., -1, :] - torch.tensor(B)).norm(dim=-1)
    return torch.where(off_b < 1e-6, 2.0, torch.where(off_b < 0.5, 0.0, 1.0))


def _refine(cost, rule: str, **config: object):
    settings = MPPIConfig(proposals=rule, **config)  # type: ignore[arg-type]
    generator = torch.Generator().manual_seed(0)
    return refine_proposals(PROPOSALS, ORIGIN, single_integrator(1.0), cost, settings, torch_noise(generator))


def test_joint_weights_are_one_softmax_over_every_sample() -> None:
    costs = torch.tensor([[0.0, math.log(2)], [math.log(2), math.log(4)]])  # weights 1, 1/2, 1/2, 1/4 before norming
    torch.testing.assert_close(mppi_weights(costs, 1.0, joint=True), torch.tensor([[4, 2], [2, 1]]) / 9.0)
    torch.testing.assert_close(mppi_weights(costs, 1.0), torch.tensor([[2, 1], [2, 1]]) / 3.0)


def test_joint_softmax_averages_two_ways_around_into_a_collision() -> None:
    """Without noise each proposal's K samples are itself: per proposal, A (cost 0) is kept; one softmax over
    all samples weights A by 1 / (1 + e^-1) and B by e^-1 / (1 + e^-1), whose mean x = tanh(1/2) = 0.462 m is
    within 0.5 m of the pedestrian."""
    per = _refine(obstacle_cost, "per-proposal", noise_sigma=0.0, temperature=1.0, num_samples=4)
    torch.testing.assert_close(per.actions, torch.tensor([[A]]))
    torch.testing.assert_close(per.costs, torch.tensor([[0.0, 1.0]]))
    joint = _refine(obstacle_cost, "joint", noise_sigma=0.0, temperature=1.0, num_samples=4)
    torch.testing.assert_close(joint.actions, torch.tensor([[[math.tanh(0.5), 0.0]]]))
    torch.testing.assert_close(joint.candidates, PROPOSALS)  # joint and best keep the proposals as candidates
    torch.testing.assert_close(joint.costs, torch.tensor([[0.0, 1.0]]))
    chosen = obstacle_cost(joint.actions[:, None], joint.actions[:, None])
    torch.testing.assert_close(chosen, torch.tensor([[100.0 + (math.tanh(0.5) - 1.0) ** 2 / 4]]))
    best = _refine(obstacle_cost, "best", noise_sigma=0.0, temperature=1.0, num_samples=4)
    torch.testing.assert_close(best.actions, torch.tensor([[A]]))


def test_best_refines_only_the_cheapest_proposal() -> None:
    """Under the cliff cost, per-proposal refinement moves B off its exact controls (cost 2 -> 0) and keeps it;
    `best` refines A alone (the cheaper as proposed, 1 < 2), and `joint` puts its weight on B's perturbed samples."""
    settings = dict(noise_sigma=0.01, temperature=0.01, num_samples=16)
    per = _refine(cliff_cost, "per-proposal", **settings)
    torch.testing.assert_close(per.costs, torch.tensor([[1.0, 0.0]]))
    assert (per.actions - torch.tensor(B)).norm() < 0.05
    best = _refine(cliff_cost, "best", **settings)
    torch.testing.assert_close(best.costs, torch.tensor([[1.0, 2.0]]))  # the proposals' own costs
    assert (best.actions - torch.tensor(A)).norm() < 0.05
    joint = _refine(cliff_cost, "joint", **settings)
    assert (joint.actions - torch.tensor(B)).norm() < 0.05


def test_proposal_rule_from_overrides_and_bad_values() -> None:
    config = mppi_config(MPPIConfig(), ["proposals = joint", "temperature=5"])
    assert (config.proposals, config.temperature) == ("joint", 5.0)
    assert MPPIConfig().proposals == "per-proposal"
    with pytest.raises(ConfigError, match="mppi.proposals must be one of per-proposal, joint, best, got 'mean'"):
        mppi_config(MPPIConfig(), ["proposals=mean"])
    with pytest.raises(ConfigError, match="proposals"):
        mppi_config(MPPIConfig(), ["proposal=joint"])  # the valid names are listed
