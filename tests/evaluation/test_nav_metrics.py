"""Navigation metrics on hand-made trajectories with known answers."""

from __future__ import annotations

import numpy as np

from imlectl.evaluation.nav_metrics import (
    clearance,
    collided,
    first_collision_step,
    goal_error,
    jerk,
    scene_metrics,
    smoothness,
    velocities,
)

DT = 0.5


def _walk(steps: int = 10, speed: float = 1.0) -> np.ndarray:
    """p_0..p_T along +x at `speed`: (T+1, 2)."""
    return np.stack([np.arange(steps + 1) * speed * DT, np.zeros(steps + 1)], axis=-1)


def test_collision_at_a_known_step() -> None:
    path = _walk()[1:]  # p_1..p_10 at x = 0.5 .. 5.0
    peds = np.broadcast_to(np.array([3.0, 0.3]), (1, 10, 2))  # standing 0.3 m off the line at x = 3
    mask = np.ones((1, 10), bool)
    # x = 3.0 at p_6 (index 5): distance 0.3; p_5 and p_7 are sqrt(0.5^2 + 0.3^2) = 0.583 m away
    assert first_collision_step(path, peds, mask, 0.5) == 5
    assert first_collision_step(path, peds, mask, 0.7) == 4
    assert first_collision_step(path, peds, mask, 0.25) == -1
    assert collided(path, peds, mask, 0.5) and not collided(path, peds, mask, 0.3)
    np.testing.assert_allclose(clearance(path, peds, mask)[4:7], [0.583095, 0.3, 0.583095], atol=1e-6)
    # a pedestrian not tracked at that step never collides
    gone = mask.copy()
    gone[0, 3:8] = False
    assert not collided(path, peds, gone, 0.7)
    assert np.isinf(clearance(path, peds, np.zeros_like(mask))).all()


def test_known_smoothness_and_jerk() -> None:
    # start at rest, then 1 m/s: v = [0, 1, 1, 1, 1]; second differences [-1, 0, 0] / dt^2
    path = _walk(steps=4)
    v = velocities(path, np.zeros(2), DT)
    np.testing.assert_allclose(v[:, 0], [0, 1, 1, 1, 1])
    assert smoothness(path, np.zeros(2), DT) == 1.0
    np.testing.assert_allclose(jerk(path, np.zeros(2), DT), (1 + 0 + 0) / 3 / DT**2)
    # constant velocity matching the start: zero
    assert smoothness(path, np.array([1.0, 0.0]), DT) == 0.0 and jerk(path, np.array([1.0, 0.0]), DT) == 0.0
    # a 90-degree turn halfway: |dv| = sqrt(2)
    turn = np.concatenate([path, path[-1] + _walk(steps=4)[1:, ::-1]])
    assert np.isclose(smoothness(turn, np.array([1.0, 0.0]), DT), np.sqrt(2))


def test_goal_error_and_scene_metrics_batch() -> None:
    paths = np.stack([_walk(), _walk(speed=0.5)])
    goal = np.array([[5.0, 0.0], [5.0, 0.0]])
    np.testing.assert_allclose(goal_error(paths, goal), [0.0, 2.5])
    peds = np.broadcast_to(np.array([3.0, 0.3]), (2, 1, 10, 2))
    mask = np.ones((2, 1, 10), bool)
    m = scene_metrics(paths, np.array([[1.0, 0.0], [0.5, 0.0]]), goal, peds, mask, DT)
    # steps are 1-based (p_1..p_H); the slow walker ends at x = 2.5, 0.583 m from the pedestrian
    np.testing.assert_array_equal(m.first_collision_step[0.5], [6, -1])
    np.testing.assert_array_equal(m.first_collision_step[0.7], [5, 10])
    np.testing.assert_array_equal(m.collision[0.5], [True, False])
    np.testing.assert_allclose(m.min_clearance_m, [0.3, 0.583095], atol=1e-6)
    np.testing.assert_allclose(m.goal_error_m, [0.0, 2.5])
    np.testing.assert_allclose(m.smoothness_mps, [0.0, 0.0])
    assert set(m.columns()) >= {"collision_0p5m", "collision_0p7m", "first_collision_step_0p5m", "jerk_mps3"}
