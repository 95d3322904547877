"""CLF goal term: zero at the goal, non-negative residual when heading to the goal fast enough."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from imlectl.control.clf import clf_penalty, clf_residual, lyapunov


def test_lyapunov_is_the_squared_distance_to_the_goal() -> None:
    goal = np.array([1.0, 2.0])
    positions = np.array([[1.0, 2.0], [4.0, 6.0]])
    np.testing.assert_allclose(lyapunov(positions, goal), [0.0, 25.0])


@pytest.mark.parametrize(("gain", "satisfied"), [(1.0, True), (0.25, True), (0.1, False), (-1.0, False)])
def test_residual_sign_for_controls_towards_the_goal(gain: float, satisfied: bool) -> None:
    goal = np.zeros(2)
    positions = np.array([[3.0, -4.0], [0.5, 0.5]])
    controls = -gain * (positions - goal)  # dV/dt = -2 gain V, so c = (2 gain - 0.5) V
    residual = clf_residual(positions, controls, goal)
    np.testing.assert_allclose(residual, (2 * gain - 0.5) * lyapunov(positions, goal))
    assert bool((residual >= 0).all()) == satisfied
    assert (clf_penalty(residual) == 0.0) == satisfied


def test_torch_batch_matches_numpy() -> None:
    rng = np.random.default_rng(0)
    p, u, g = rng.normal(size=(4, 7, 2)), rng.normal(size=(4, 7, 2)), rng.normal(size=(4, 2))
    expected = clf_penalty(clf_residual(p, u, g))
    got = clf_penalty(clf_residual(torch.tensor(p), torch.tensor(u), torch.tensor(g)))
    torch.testing.assert_close(got, torch.tensor(expected))
    assert (expected <= 0).all()
