"""CBF geometry on hand-made scenes, for numpy arrays and torch tensors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from imlectl.control.cbf import (
    barrier,
    cbf_penalty,
    cbf_residual,
    constant_velocity_prediction,
    min_clearance,
    step_clearance,
)


def test_barrier_is_negative_exactly_inside_the_radius() -> None:
    distances = np.array([0.0, 0.25, 0.5, 0.75, 0.875, 1.0, 1.125, 1.5, 4.0])
    robot = np.stack([distances, np.zeros_like(distances)], -1)  # (T, 2) along the x axis
    obstacle = np.zeros((1, len(distances), 2))  # one obstacle at the origin
    h = barrier(robot, obstacle, radius=1.0)[0]
    assert h.shape == (len(distances),)
    np.testing.assert_array_equal(h < 0, distances < 1.0)
    assert h[distances == 1.0] == 0.0
    np.testing.assert_allclose(h, distances**2 - 1.0)


def test_constant_velocity_prediction_is_exact_for_a_straight_walker() -> None:
    dt, horizon = 0.4, 20
    start, velocity = np.array([1.5, -2.0]), np.array([1.25, 0.5])
    truth = start + dt * np.arange(1, horizon + 1)[:, None] * velocity
    predicted = constant_velocity_prediction(start, velocity, horizon, dt)
    np.testing.assert_allclose(predicted, truth, atol=1e-12)
    starts, velocities = torch.tensor(np.array([[start, start]])), torch.tensor(np.array([[velocity, -velocity]]))
    batch = constant_velocity_prediction(starts, velocities, horizon, dt)
    assert batch.shape == (1, 2, horizon, 2)
    torch.testing.assert_close(batch[0, 0], torch.tensor(truth))


def test_residual_is_the_time_derivative_of_the_barrier_plus_alpha_h() -> None:
    rng = np.random.default_rng(0)
    p, u, po, uo = (rng.normal(size=2) for _ in range(4))
    eps, radius, alpha = 1e-6, 0.7, 1.0

    def h(t: float) -> float:
        return float(barrier((p + t * u)[None], (po + t * uo)[None, None], radius)[0, 0])

    derivative = (h(eps) - h(-eps)) / (2 * eps)
    residual = cbf_residual(p[None], u[None], po[None, None], uo[None, None], radius, alpha)[0, 0]
    assert residual == pytest.approx(derivative + alpha * h(0.0), rel=1e-6)


def test_penalty_keeps_negative_parts_and_weights_the_worst_obstacles() -> None:
    residual = np.array([[-1.0, 2.0], [-3.0, -0.5], [4.0, -2.0]])  # (M=3, T=2)
    assert cbf_penalty(residual) == pytest.approx(-1.0 - 3.0 - 0.5 - 2.0)
    mask = np.array([[True, True], [False, True], [True, True]])
    assert cbf_penalty(residual, mask) == pytest.approx(-1.0 - 0.5 - 2.0)
    # step 0: worst -3 (weight 2), then -1 (weight 1); step 1: -2 (2), -0.5 (1)
    assert cbf_penalty(residual, worst_k=2) == pytest.approx(-6.0 - 1.0 - 4.0 - 0.5)
    assert cbf_penalty(np.array([[1.0, 0.0]])) == 0.0


def test_numpy_and_torch_agree_with_batch_dims_and_gradients() -> None:
    rng = np.random.default_rng(1)
    p, u = rng.normal(size=(3, 5, 2)), rng.normal(size=(3, 5, 2))
    po, uo = rng.normal(size=(3, 4, 5, 2)), rng.normal(size=(3, 4, 5, 2))
    mask = rng.random((3, 4, 5)) < 0.7
    expected = cbf_penalty(cbf_residual(p, u, po, uo, 1.0), mask, worst_k=3)
    tp = torch.tensor(p, requires_grad=True)
    got = cbf_penalty(cbf_residual(tp, torch.tensor(u), torch.tensor(po), torch.tensor(uo), 1.0), torch.tensor(mask), 3)
    torch.testing.assert_close(got, torch.tensor(expected))
    got.sum().backward()
    assert tp.grad is not None and torch.isfinite(tp.grad).all()
    clear_np = min_clearance(p, po, mask)
    clear_torch = min_clearance(torch.tensor(p), torch.tensor(po), torch.tensor(mask))
    torch.testing.assert_close(clear_torch, torch.tensor(clear_np))


def test_clearance_without_obstacles_is_infinite() -> None:
    robot = np.zeros((2, 6, 2))
    none = np.zeros((2, 0, 6, 2))
    assert np.isinf(min_clearance(robot, none, np.zeros((2, 0, 6), dtype=bool))).all()
    absent = np.ones((2, 3, 6, 2))
    assert np.isinf(step_clearance(robot, absent, np.zeros((2, 3, 6), dtype=bool))).all()
    assert torch.isinf(
        min_clearance(torch.zeros(2, 6, 2), torch.zeros(2, 0, 6, 2), torch.zeros(2, 0, 6, dtype=torch.bool))
    ).all()
