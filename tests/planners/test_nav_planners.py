"""Navigation planners (straight, mppi, imle, imle-mppi) and the shared cost on hand-made scenes.

The IMLE planners use a generator with random weights (the trained path is in tests/evaluation/test_navigation.py):
shapes, timings, selection by cost and the checks on the time grid do not depend on the weights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from nav_helpers import random_nav_generator

from imlectl.control.nav_cost import NavCostConfig, NavScene, nav_cost, nav_cost_terms, padded_obstacles
from imlectl.errors import ConfigError
from imlectl.planners.base import Plan, PlanTimings
from imlectl.planners.imle_nav import IMLEMPPIPlanner, NavIMLEPlanner, compiled_nav_cost, proposal_mppi
from imlectl.planners.mppi import MPPIConfig, MPPIPlanner
from imlectl.planners.mppi_config import PROPOSAL_RULES
from imlectl.planners.nav_base import NavPlanContext, shifted_controls
from imlectl.planners.nav_tensors import cost_scene
from imlectl.planners.registry import PLANNERS, build_planner
from imlectl.planners.straight import StraightPlanner

H, DT = 20, 0.4


def _context(**overrides: object) -> NavPlanContext:
    """Robot at the origin walking +x at 1 m/s, goal 8 m ahead; one pedestrian standing in the way at (4, 0),
    one absent slot."""
    values = dict(
        observation=np.array([[0.0, 0.0, 1.0, 0.0]], np.float32),
        goal=np.array([[8.0, 0.0]], np.float32),
        neighbours=np.array([[[4.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]], np.float32),
        neighbour_mask=np.array([[True, False]]),
        ego_history=np.tile(np.array([0.0, 0.0, 1.0, 0.0], np.float32), (1, 9, 1)),
        radius_m=0.5,
        horizon=H,
        dt_s=DT,
    )
    return NavPlanContext(**(values | overrides))


def test_straight_line_arrives_at_the_goal_after_the_horizon() -> None:
    plan = StraightPlanner().plan(_context())
    assert plan.trajectory.shape == (1, H, 4) and plan.candidates.shape == (1, 1, H, 4) and plan.costs.shape == (1, 1)
    np.testing.assert_allclose(plan.trajectory[0, -1, :2], [8.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(plan.trajectory[0, :, 2:], np.tile([1.0, 0.0], (H, 1)), atol=1e-6)
    np.testing.assert_allclose(plan.trajectory[0, 0, :2], [DT, 0.0], atol=1e-6)  # p_1 = p_0 + dt u_0


def test_cost_prefers_going_around_the_pedestrian() -> None:
    ctx = _context()
    through = np.tile([1.0, 0.0], (H, 1))
    around = through.copy()
    around[6:10, 1], around[10:14, 1] = 0.6, -0.6  # a 1 m detour to y = 2.4 and back
    controls = torch.tensor(np.stack([through, around])[None], dtype=torch.float32)
    scene = cost_scene(ctx)
    terms = nav_cost_terms(controls, scene, NavCostConfig())
    assert terms["clearance"][0, 0] > terms["clearance"][0, 1]
    assert terms["cbf"][0, 0] > terms["cbf"][0, 1] >= 0
    assert "previous" not in terms
    costs = nav_cost(controls, scene, NavCostConfig())
    assert costs[0, 0] > costs[0, 1]
    # without the pedestrian, the straight line is the cheaper one
    empty = dataclasses.replace(scene, obstacle_mask=torch.zeros(1, 2, dtype=torch.bool))
    assert nav_cost(controls, empty, NavCostConfig())[0, 0] < nav_cost(controls, empty, NavCostConfig())[0, 1]


def test_mppi_warm_start_and_avoidance() -> None:
    cold = MPPIPlanner(MPPIConfig(noise_sigma=0.0), num_candidates=4).plan(_context())
    np.testing.assert_allclose(cold.trajectory, StraightPlanner().plan(_context()).trajectory, atol=1e-5)
    previous = Plan(cold.trajectory * 0 + 0.5, cold.candidates, cold.costs, PlanTimings(0, 0, 0))
    warm = MPPIPlanner(MPPIConfig(noise_sigma=0.0), num_candidates=4).plan(_context(previous=previous))
    np.testing.assert_allclose(warm.trajectory[..., 2:], 0.5, atol=1e-6)  # the shifted previous plan is the nominal

    planner = MPPIPlanner(MPPIConfig(num_samples=256, iterations=5, max_action_norm=2.5))
    plan = planner.plan(_context(), generator=torch.Generator().manual_seed(0))
    assert plan.candidates.shape == (1, 256, H, 4) and plan.costs.shape == (1, 256)
    gap = np.linalg.norm(plan.trajectory[0, :, :2] - np.array([4.0, 0.0]), axis=-1).min()
    assert gap > 0.5  # the pedestrian standing on the line is avoided
    assert plan.timings.refine_ms > 0
    again = planner.plan(_context(), generator=torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(plan.trajectory, again.trajectory)


def test_shifted_controls() -> None:
    controls = np.arange(5, dtype=np.float32)[None, :, None].repeat(2, axis=2)
    plan = Plan(np.concatenate([controls, controls], -1), controls[:, None], np.zeros((1, 1)), PlanTimings(0, 0, 0))
    np.testing.assert_array_equal(shifted_controls(plan, 0.0, 0.4, 5)[0, :, 0], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(shifted_controls(plan, 0.8, 0.4, 5)[0, :, 0], [2, 3, 4, 4, 4])
    np.testing.assert_array_equal(shifted_controls(plan, 0.3, 0.4, 5)[0, :, 0], [0, 1, 2, 3, 4])


def test_imle_planners_generate_select_and_refine() -> None:
    model, info = random_nav_generator()
    imle = NavIMLEPlanner(model, info, num_candidates=16)
    plan = imle.plan(_context(), generator=torch.Generator().manual_seed(0))
    assert plan.candidates.shape == (1, 16, H, 4) and plan.costs.shape == (1, 16)
    np.testing.assert_array_equal(plan.trajectory[0], plan.candidates[0, plan.costs[0].argmin()])
    positions = plan.candidates[0, :, :, :2]
    np.testing.assert_allclose(positions, DT * np.cumsum(plan.candidates[0, :, :, 2:], axis=1), atol=1e-5)
    assert plan.timings.refine_ms == 0 and plan.timings.generate_ms > 0

    mixed = IMLEMPPIPlanner(model, info, num_candidates=16)
    refined = mixed.plan(_context(), generator=torch.Generator().manual_seed(0))
    assert refined.candidates.shape == (1, 16, H, 4) and refined.timings.refine_ms > 0
    # refining each proposal over perturbations that include itself can only lower the best cost much or keep it
    assert refined.costs.min() <= plan.costs.min() + 1.0


def test_imle_mppi_proposal_rules() -> None:
    """joint and best keep IMLE's proposals, with IMLE's costs, as candidates; per-proposal keeps the refined ones."""
    model, info = random_nav_generator()
    imle = NavIMLEPlanner(model, info, num_candidates=8).plan(_context(), generator=torch.Generator().manual_seed(0))
    for rule in PROPOSAL_RULES:
        planner = IMLEMPPIPlanner(model, info, 8, mppi=dataclasses.replace(proposal_mppi(), proposals=rule))
        plan = planner.plan(_context(), generator=torch.Generator().manual_seed(0))
        assert planner.proposal_rule == rule
        assert plan.candidates.shape == (1, 8, H, 4) and plan.costs.shape == (1, 8)
        np.testing.assert_allclose(plan.trajectory[0, :, :2], DT * np.cumsum(plan.trajectory[0, :, 2:], 0), atol=1e-5)
        if rule == "per-proposal":
            np.testing.assert_allclose(plan.trajectory[0], plan.candidates[0, plan.costs[0].argmin()], atol=1e-6)
        else:
            np.testing.assert_allclose(plan.candidates, imle.candidates, atol=1e-6)
            np.testing.assert_allclose(plan.costs, imle.costs, rtol=1e-5)


def test_time_grid_and_registry_checks() -> None:
    model, info = random_nav_generator(horizon=40, dt=0.2)
    with pytest.raises(ConfigError, match="trained for H 40"):
        NavIMLEPlanner(model, info, 8).plan(_context())
    assert build_planner("straight", None).name == "straight"
    assert build_planner("mppi", None, num_candidates=32).num_candidates == 32
    refined = build_planner("mppi", None, mppi=["temperature=5", "noise_sigma=0.3"], cost=NavCostConfig(goal_weight=2))
    assert (refined.mppi.temperature, refined.mppi.noise_sigma, refined.cost.goal_weight) == (5.0, 0.3, 2.0)
    assert PLANNERS["imle-mppi"].refines_proposals and not PLANNERS["mppi"].refines_proposals
    with pytest.raises(ConfigError, match="refines no proposals"):
        build_planner("mppi", None, mppi=["proposals=joint"])
    with pytest.raises(ConfigError, match="samples per plan are `num_candidates`"):
        build_planner("mppi", None, mppi=["num_samples=8"])
    with pytest.raises(ConfigError, match="`planner` straight has none"):
        build_planner("straight", None, mppi=["temperature=5"])
    with pytest.raises(ConfigError, match="needs `checkpoint`"):
        build_planner("imle-mppi", None)
    with pytest.raises(ConfigError, match="radius"):
        _context(radius_m=-1.0)


def test_cost_cbf_term_matches_the_control_library() -> None:
    from imlectl.control.cbf import cbf_penalty, cbf_residual, constant_velocity_prediction

    ctx = _context(neighbours=np.array([[[4.0, 0.3, -0.5, 0.1], [2.0, -1.0, 0.0, 0.4]]], np.float32))
    ctx = NavPlanContext(**{**vars(ctx), "neighbour_mask": np.array([[True, True]])})
    scene = cost_scene(ctx)
    controls = torch.randn(1, 5, H, 2, generator=torch.Generator().manual_seed(0))
    term = nav_cost_terms(controls, scene, NavCostConfig(cbf_weight=1.0))["cbf"]
    start = torch.cat([scene.position[:, None, None].expand(1, 5, 1, 2), DT * controls.cumsum(-2)[:, :, :-1]], 2)
    future = constant_velocity_prediction(scene.obstacles, scene.obstacle_velocities, H - 1, DT)
    obstacles = torch.cat([scene.obstacles[:, :, None], future], 2)[:, None]  # (B, 1, M, T, 2) at t = 0..T-1
    velocity = scene.obstacle_velocities[:, None, :, None].expand(1, 1, 2, H, 2)
    expected = -cbf_penalty(cbf_residual(start, controls, obstacles, velocity, 0.5))
    torch.testing.assert_close(term, expected, rtol=1e-4, atol=1e-4)


def test_cost_ignores_empty_pedestrian_slots() -> None:
    """An empty slot (masked path) costs exactly what leaving it out (all-present path) costs."""
    gen = torch.Generator().manual_seed(4)
    obstacles, velocities = torch.randn(1, 3, 2, generator=gen), torch.randn(1, 3, 2, generator=gen)
    common = dict(
        position=torch.zeros(1, 2), velocity=torch.ones(1, 2), goal=torch.full((1, 2), 4.0), radius_m=0.5, dt_s=DT
    )
    with_empty = NavScene(
        obstacles=obstacles, obstacle_velocities=velocities, obstacle_mask=torch.tensor([[True, False, True]]), **common
    )
    without = NavScene(
        obstacles=obstacles[:, [0, 2]], obstacle_velocities=velocities[:, [0, 2]],
        obstacle_mask=torch.ones(1, 2, dtype=torch.bool), **common,
    )  # fmt: skip
    controls = torch.randn(1, 16, H, 2, generator=gen)
    config = NavCostConfig()
    torch.testing.assert_close(nav_cost(controls, with_empty, config), nav_cost(controls, without, config))


@pytest.mark.slow
def test_compiled_cost_is_the_eager_cost() -> None:
    """graph "compiled" runs the cost through torch.compile (imlectl/models/frozen.py): same values, for masked,
    dense and single-pedestrian scenes (padded with empty slots) and with a previous plan."""
    compiled = compiled_nav_cost()
    gen = torch.Generator().manual_seed(5)
    common = dict(
        position=torch.zeros(1, 2), velocity=torch.ones(1, 2), goal=torch.full((1, 2), 4.0), radius_m=0.5, dt_s=DT
    )
    masks = (
        torch.tensor([[True, False, True]]),
        torch.ones(1, 3, dtype=torch.bool),
        torch.ones(1, 1, dtype=torch.bool),
    )
    for mask, previous in zip(masks, (None, None, torch.randn(1, H, 2, generator=gen)), strict=True):
        count = mask.shape[1]
        obstacles, velocities = torch.randn(2, 1, count, 2, generator=gen)
        scene = NavScene(
            obstacles=obstacles, obstacle_velocities=velocities, obstacle_mask=mask, previous=previous, **common
        )
        assert scene.dense == bool(mask.all())
        controls = torch.randn(1, 32, H, 2, generator=gen)
        expected = nav_cost(controls, scene, NavCostConfig())
        torch.testing.assert_close(nav_cost(controls, padded_obstacles(scene, 5), NavCostConfig()), expected)
        torch.testing.assert_close(compiled(controls, scene, NavCostConfig()), expected)


@pytest.mark.slow
def test_compiled_cost_serves_every_step_count_from_four_graphs() -> None:
    """Under replan the steps left shrink from H to 1: after one plan through each of the four graphs (masked or
    dense, with or without a previous plan) at the full horizon, no step count compiles another, and each gives
    the eager cost of its first steps (the last two run eager: MIN_COMPILED_STEPS)."""
    compiled = compiled_nav_cost()
    gen = torch.Generator().manual_seed(6)
    config = NavCostConfig()

    def scene(mask: torch.Tensor, previous: bool, steps: int | None) -> NavScene:
        obstacles, velocities = torch.randn(2, 1, mask.shape[1], 2, generator=gen)
        return NavScene(
            obstacles=obstacles, obstacle_velocities=velocities, obstacle_mask=mask,
            previous=torch.randn(1, H, 2, generator=gen) if previous else None, position=torch.zeros(1, 2),
            velocity=torch.ones(1, 2), goal=torch.full((1, 2), 4.0), radius_m=0.5, dt_s=DT, steps=steps,
        )  # fmt: skip

    variants = [
        (mask, previous)
        for mask in (torch.tensor([[True, False, True]]), torch.ones(1, 4, dtype=torch.bool))
        for previous in (False, True)
    ]
    for mask, previous in variants:
        compiled(torch.randn(1, 32, H, 2, generator=gen), scene(mask, previous, None), config)
    with torch._dynamo.config.patch(error_on_recompile=True):
        for mask, previous in variants:
            for steps in range(H, 0, -1):
                case = scene(mask, previous, steps)
                controls = torch.randn(1, 48, H, 2, generator=gen)
                expected = nav_cost(controls[..., :steps, :], dataclasses.replace(
                    case, steps=None, previous=None if case.previous is None else case.previous[:, :steps]
                ), config)  # fmt: skip
                torch.testing.assert_close(compiled(controls, case, config), expected, rtol=1e-5, atol=1e-4)
