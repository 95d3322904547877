"""The replan protocol on hand-made scenes with known answers: a pedestrian who walks into the straight line at a
known step, and a group that starts walking only after the first plan, which replanning avoids and one open-loop
plan does not. Real planners (straight, mppi), no checkpoint."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from imlectl.control.nav_cost import NavCostConfig, nav_cost
from imlectl.errors import ConfigError
from imlectl.evaluation.navigation import NavScenes, check_protocol, navigation_metrics, run_scenes
from imlectl.planners.mppi import MPPIConfig, MPPIPlanner
from imlectl.planners.nav_base import MAX_SPEED_MPS, NavigationPlanner, NavPlanContext, straight_controls
from imlectl.planners.nav_tensors import cost_scene
from imlectl.planners.registry import build_planner

H, DT, PAST = 20, 0.4, 4  # 8 s at 0.4 s, as nav-h20; the robot goes (0, 0) -> (8, 0) at 1 m/s on the line
CROSSING_STEP = 10  # the robot is at (4, 0) at step 10


def crossing(xs: tuple[float, ...] = (4.0,), stand_until: int = -PAST - 1) -> NavScenes:
    """Pedestrians at x in `xs` who walk +y at 1 m/s and cross y = 0 at CROSSING_STEP; up to step `stand_until`
    they stand still (recorded velocity 0) where they start walking. Steps -PAST..0 are the history."""
    t = np.arange(-PAST, H + 1)
    states = np.zeros((1, len(xs), len(t), 4), np.float32)
    states[0, :, :, 0] = np.asarray(xs)[:, None]
    states[0, :, :, 1] = 0.4 * (np.maximum(t, stand_until) - CROSSING_STEP)
    states[0, :, :, 3] = np.where(t > stand_until, 1.0, 0.0)  # the backward difference of y, per second
    return NavScenes(
        window_id=np.array([0]),
        scene=np.array(["hand-made"]),
        scene_set=np.array(["hand-made"]),
        ego_history=np.zeros((1, PAST + 1, 4), np.float32),  # at rest at the origin
        goal=np.array([[8.0, 0.0]], np.float32),
        neighbour_history=states[:, :, : PAST + 1],
        neighbour_mask=np.ones((1, len(xs)), bool),
        neighbour_future=states[:, :, PAST + 1 :],
        neighbour_future_mask=np.ones((1, len(xs), H), bool),
        horizon=H,
        dt_s=DT,
    )


def _evaluate(planner: str | MPPIPlanner, data: NavScenes, protocol: str, seed: int = 0):
    built = build_planner(planner, None) if isinstance(planner, str) else planner
    results = run_scenes(built, data, radius=0.5, seed=seed, protocol=protocol)
    return results, navigation_metrics(data, results, 0.5)


@pytest.mark.parametrize("protocol", ["open-loop", "replan"])
def test_pedestrian_walking_into_the_line_collides_at_the_known_step(protocol: str) -> None:
    data = crossing()
    results, metrics = _evaluate("straight", data, protocol)
    # distance at step t: 0.4 |t - 10| sqrt(2): 0 at step 10, 0.57 m at steps 9 and 11
    assert metrics.first_collision_step[0.5][0] == CROSSING_STEP
    assert metrics.first_collision_step[0.7][0] == CROSSING_STEP - 1
    assert metrics.min_clearance_m[0] == pytest.approx(0.0, abs=1e-5)
    # the straight line replanned over the steps left is the same line, on the goal at the end
    np.testing.assert_allclose(results[0].path[:, 0], 0.4 * np.arange(H + 1), atol=1e-4)
    np.testing.assert_allclose(results[0].path[:, 1], 0.0, atol=1e-5)
    assert metrics.goal_error_m[0] < 1e-4
    assert len(results[0].records) == (H if protocol == "replan" else 1)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_replanning_avoids_a_group_that_starts_walking_after_the_first_plan(seed: int) -> None:
    # three pedestrians 0.8 m apart stand 2.4 m beside the line until step 4, then walk across it
    data = crossing(xs=(3.2, 4.0, 4.8), stand_until=4)
    # noise 0.5 m/s explores far enough for a 2.4 m detour; at the default 0.1 m/s (the paper's MPPI under
    # replanning, docs/benchmarks.md) MPPI keeps closer to the line and this group still reaches it
    wide = MPPIPlanner(MPPIConfig(noise_sigma=0.5, max_action_norm=MAX_SPEED_MPS))
    _, open_loop = _evaluate(wide, data, "open-loop", seed)
    _, replan = _evaluate(wide, data, "replan", seed)
    # one plan from t = 0 forecasts them standing still: it passes at about step 10, among them
    assert open_loop.first_collision_step[0.5][0] in (CROSSING_STEP - 1, CROSSING_STEP)
    # replanning sees them walk from step 4 on and keeps clear (measured: 1.8-2.3 m), still reaching the goal
    assert not replan.collision[0.7][0] and replan.min_clearance_m[0] > 1.0
    assert replan.goal_error_m[0] < 1.0


class _Recording(NavigationPlanner):
    """A real planner that records the steps left, the observed pedestrian y and the warm start of each plan."""

    def __init__(self, name: str):
        self.planner = build_planner(name, None)
        self.name, self.num_candidates, self.cost = name, self.planner.num_candidates, self.planner.cost
        self.steps_left: list[int | None] = []
        self.observed_y: list[float] = []
        self.warm: list[tuple[bool, float]] = []

    def reset(self) -> None:
        self.steps_left.clear()
        self.observed_y.clear()
        self.warm.clear()

    def plan(self, ctx: NavPlanContext, *, generator=None):
        self.steps_left.append(ctx.steps_left)
        self.observed_y.append(float(ctx.neighbours[0, 0, 1]))
        self.warm.append((ctx.previous is not None, ctx.previous_shift_s))
        return self.planner.plan(ctx, generator=generator)


def test_replan_plans_over_the_steps_left_on_the_recorded_pedestrians() -> None:
    planner = _Recording("mppi")
    data = crossing()
    run_scenes(planner, data, radius=0.5, seed=0, protocol="replan")
    assert planner.steps_left == list(range(H, 0, -1))
    np.testing.assert_allclose(planner.observed_y, 0.4 * (np.arange(H) - CROSSING_STEP), atol=1e-6)
    assert planner.warm == [(False, DT)] + [(True, DT)] * (H - 1)  # the previous plan, shifted one step


def test_observe_next_sees_the_pedestrians_one_step_ahead() -> None:
    planner = _Recording("straight")
    run_scenes(planner, replace(crossing(), observe_ahead=1), radius=0.5, seed=0, protocol="replan")
    np.testing.assert_allclose(planner.observed_y, 0.4 * (np.arange(1, H + 1) - CROSSING_STEP), atol=1e-6)


def _context(steps_left: int | None) -> NavPlanContext:
    return NavPlanContext(
        observation=np.zeros((1, 4), np.float32),
        goal=np.array([[8.0, 0.0]], np.float32),
        neighbours=np.array([[[4.0, -1.0, 0.0, 1.0]]], np.float32),
        neighbour_mask=np.ones((1, 1), bool),
        horizon=H,
        dt_s=DT,
        steps_left=steps_left,
    )


def test_steps_left_moves_the_goal_and_the_cost_ignores_the_padding() -> None:
    line = straight_controls(_context(5))
    np.testing.assert_allclose(line[0, :5], [[4.0, 0.0]] * 5)  # 8 m in 5 steps of 0.4 s
    np.testing.assert_allclose(line[0, 5:], 0.0)  # then at rest on the goal
    controls = torch.randn(1, 3, H, 2, generator=torch.Generator().manual_seed(0))
    short, full = cost_scene(_context(5)), cost_scene(_context(None))
    padded = controls.clone()
    padded[..., 5:, :] = 100.0  # anything past the steps left
    config = NavCostConfig()
    np.testing.assert_allclose(nav_cost(padded, short, config), nav_cost(controls[..., :5, :], full, config), rtol=1e-5)
    assert not np.allclose(nav_cost(controls, full, config), nav_cost(controls, short, config))


def test_bad_input() -> None:
    with pytest.raises(ConfigError, match="`protocol` must be one of open-loop, replan, got 'mpc'"):
        check_protocol("mpc")
    with pytest.raises(ConfigError, match="`closed_loop` replans at `rate` on its own"):
        check_protocol("replan", closed_loop=True)
    with pytest.raises(ConfigError, match="steps left must be in 1..20"):
        _context(0)
    scene = crossing()
    with pytest.raises(ConfigError, match="horizon H 30 is longer than the scenes"):
        replace(scene, horizon=30)
