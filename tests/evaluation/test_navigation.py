"""End to end on the real ETH/UCY files: a tiny nav-h20 run, all four planners open loop on a handful of UCY
scenes, closed loop on one scene, the evaluation artifacts, the report table and PNGs, and the bad inputs."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from nav_helpers import small_windows, tiny_nav_run

from imlectl.errors import ConfigError
from imlectl.evaluation.navigation import (
    WARMUP_PLANS,
    evaluate_navigation,
    load_eval_scenes,
    read_navigation_evaluation,
    warm_up,
    write_navigation_evaluation,
)
from imlectl.planners.nav_base import NavigationPlanner
from imlectl.planners.registry import build_planner
from imlectl.reports.navigation import (
    navigation_table,
    planner_label,
    plot_navigation_scenes,
    scene_breakdown_table,
)

PLANNERS = ("straight", "mppi", "imle", "imle-mppi")


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> tuple[Path, Path]:
    return small_windows(tmp_path_factory, project_data), tiny_nav_run(tmp_path_factory, project_data)


def _planner(name: str, run: Path, **kwargs: object):
    return build_planner(name, None if name in ("straight", "mppi") else run, **kwargs)


def test_open_loop_all_planners_and_report(setup: tuple[Path, Path], tmp_path: Path) -> None:
    windows, run = setup
    outs = []
    for name in PLANNERS:
        results = evaluate_navigation(_planner(name, run), windows, scenes=3, radius=0.5, seed=0)
        out = tmp_path / name
        summary = write_navigation_evaluation(out, results)
        outs.append(out)
        back = read_navigation_evaluation(out)
        assert back.summary == summary and back.summary.planner == name and back.summary.task == "ucy"
        assert back.scenes.num_rows == 3 and back.latency.num_rows == 3
        assert 0 <= summary.collision_rate_0p5m <= summary.collision_rate_0p7m <= 1
        assert summary.plans_per_s > 0 and summary.latency_p99_ms >= summary.latency_median_ms
        roll = back.rollouts
        assert roll["paths"].shape == (3, 21, 2) and roll["plans"].shape == (3, 20, 4)
        # the executed path is the plan, from the window's start
        np.testing.assert_allclose(roll["paths"][:, 1:], roll["plans"][..., :2], atol=1e-5)
        np.testing.assert_allclose(roll["paths"][:, 0], roll["start_states"][:, :2])
    straight = read_navigation_evaluation(outs[0])
    assert straight.summary.goal_error_m < 1e-4  # the line ends on the goal
    again = evaluate_navigation(_planner("imle-mppi", run), windows, scenes=3, radius=0.5, seed=0)
    np.testing.assert_array_equal(
        np.stack([r.path for r in again.results]), read_navigation_evaluation(outs[3]).rollouts["paths"]
    )

    table = navigation_table(outs)
    assert table.splitlines()[0] == "| Metric | straight | mppi | imle | imle-mppi |"
    assert "Collision radius = 0.5 m" in table and "Plans per second" in table and "Jerk" in table
    breakdown = scene_breakdown_table(outs).splitlines()
    columns = " | ".join(f"{p}, cost r 0.5 m" for p in PLANNERS)
    assert breakdown[0] == f"| recording (scenes) | {columns} |"
    scenes = straight.scenes.to_pydict()
    for name in sorted(set(scenes["scene"])):
        hits = [c for n, c in zip(scenes["scene"], scenes["collision_0p5m"], strict=True) if n == name]
        row = next(line for line in breakdown if line.startswith(f"| {name} ({len(hits)}) |"))
        assert row.split("|")[2].strip() == f"{100 * np.mean(hits):.1f}"  # the straight column, by hand
    pngs = plot_navigation_scenes(outs[3], tmp_path / "png", count=2)
    assert len(pngs) == 2 and all(p.stat().st_size > 5000 for p in pngs)


def test_closed_loop_one_scene(setup: tuple[Path, Path], tmp_path: Path) -> None:
    windows, run = setup
    scene = int(load_eval_scenes(windows, 2).window_id[1])
    results = evaluate_navigation(
        _planner("imle-mppi", run, num_candidates=8),
        windows,
        scenes=[scene],
        radius=0.7,
        seed=0,
        closed_loop=True,
        rate_hz=5,
    )
    s = results.summary
    assert s.closed_loop and s.batch == 8 and s.scenes == 1
    assert s.plans == 40  # 8 s at 5 Hz
    assert s.deadline_misses + round(s.achieved_rate_hz * 8) == 40
    assert results.results[0].path.shape == (21, 2) and results.results[0].tick_path.shape == (41, 2)
    np.testing.assert_allclose(results.results[0].path[-1], results.results[0].tick_path[-1], atol=1e-5)
    out = tmp_path / "closed"
    write_navigation_evaluation(out, results)
    back = read_navigation_evaluation(out)
    assert back.latency.num_rows == 40 and back.scenes.column("window_id").to_pylist() == [scene]
    assert navigation_table([out]).splitlines()[0] == "| Metric | imle-mppi (closed loop 5 Hz) |"


class _SlowOnSomeCalls(NavigationPlanner):
    """A real planner whose calls number 3 and 6 take 0.25 s longer (a busy CPU), to exercise the deadline."""

    def __init__(self, planner, slow: tuple[int, ...] = (3, 6)):
        self.planner, self.slow, self.calls = planner, slow, 0
        self.name, self.num_candidates, self.cost = planner.name, planner.num_candidates, planner.cost

    def reset(self) -> None:
        self.calls = 0

    def plan(self, ctx, *, generator=None):
        self.calls += 1
        if self.calls in self.slow:
            time.sleep(0.25)
        return self.planner.plan(ctx, generator=generator)


def test_closed_loop_deadline_misses_keep_the_previous_plan(setup: tuple[Path, Path]) -> None:
    windows, _ = setup
    planner = _SlowOnSomeCalls(build_planner("straight", None))
    results = evaluate_navigation(planner, windows, scenes=1, radius=0.5, seed=0, closed_loop=True, rate_hz=5)
    records = results.results[0].records
    assert [i for i, r in enumerate(records) if not r.on_time] == [2, 5]  # calls 3 and 6 (1-based)
    assert results.summary.deadline_misses == 2 and results.summary.achieved_rate_hz == 38 / 8


def test_bad_input(setup: tuple[Path, Path], tiny_run: Path) -> None:
    windows, run = setup
    straight = build_planner("straight", None)
    with pytest.raises(ConfigError, match="radius"):
        evaluate_navigation(straight, windows, scenes=2, radius=-1, seed=0)
    with pytest.raises(ConfigError, match="`rate` must be > 0 for `closed_loop`"):
        evaluate_navigation(straight, windows, scenes=2, radius=0.5, seed=0, closed_loop=True, rate_hz=0)
    with pytest.raises(ConfigError, match="not in the evaluation set"):
        evaluate_navigation(straight, windows, scenes=[123456], radius=0.5, seed=0)
    with pytest.raises(ConfigError, match="`scenes` must be in 1[.][.]"):
        evaluate_navigation(straight, windows, scenes=11, radius=0.5, seed=0)
    maze = build_planner("imle", tiny_run)  # the Maze2D IMLE planner
    with pytest.raises(ConfigError, match="not a navigation planner"):
        evaluate_navigation(maze, windows, scenes=1, radius=0.5, seed=0)
    other = _planner("imle", run)
    other.horizon, other.dt_s = 40, 0.2  # as a nav-h40 checkpoint would say
    with pytest.raises(ConfigError, match="trained for H 40"):
        evaluate_navigation(other, windows, scenes=1, radius=0.5, seed=0)


def test_full_track_keeps_only_pedestrians_recorded_at_every_step(setup: tuple[Path, Path]) -> None:
    windows, _ = setup
    present, full = load_eval_scenes(windows, 10), load_eval_scenes(windows, 10, "full-track")
    expected = present.neighbour_mask & present.neighbour_future_mask.all(axis=-1)
    np.testing.assert_array_equal(full.neighbour_mask, expected)
    assert expected.sum() < present.neighbour_mask.sum()  # some zara1 pedestrian leaves within 8 s
    _, mask = full.pedestrians()
    assert (mask == full.neighbour_mask[..., None]).all()  # a kept pedestrian is present at every step
    straight = build_planner("straight", None)
    kept = evaluate_navigation(straight, windows, scenes=10, radius=0.5, seed=0, pedestrians="full-track")
    every = evaluate_navigation(straight, windows, scenes=10, radius=0.5, seed=0)
    assert kept.summary.pedestrians == "full-track" and every.summary.pedestrians == "present"
    # a scene with nobody recorded at every step stays in the set (as in CFM-MPPI's code) and is counted
    assert kept.summary.scenes_without_pedestrians == int((~expected.any(axis=1)).sum()) > 0
    assert every.summary.scenes_without_pedestrians == 0
    # the same path, checked against a subset of the pedestrians: never more collisions, never less clearance
    np.testing.assert_array_equal(np.stack([r.path for r in kept.results]), np.stack([r.path for r in every.results]))
    assert (kept.metrics.min_clearance_m >= every.metrics.min_clearance_m).all()
    assert planner_label(kept.summary) == "straight (full-track pedestrians)"
    assert planner_label(every.summary) == "straight"
    with pytest.raises(ConfigError, match="`pedestrians` must be one of"):
        load_eval_scenes(windows, 2, "everyone")


class _CountsPedestrians(NavigationPlanner):
    """A real planner that records how many pedestrians each planned context holds, and its warm starts."""

    def __init__(self, planner, compiled: bool):
        self.planner, self.compiled, self.seen, self.warm_started = planner, compiled, [], 0
        self.name, self.num_candidates, self.cost = planner.name, planner.num_candidates, planner.cost

    def reset(self) -> None:
        """Stateless."""

    def plan(self, ctx, *, generator=None):
        self.seen.append(int(ctx.neighbour_mask.sum()))
        self.warm_started += ctx.previous is not None
        return self.planner.plan(ctx, generator=generator)


def test_compiled_planners_also_warm_up_warm_started(setup: tuple[Path, Path]) -> None:
    windows, _ = setup
    data = load_eval_scenes(windows, 10)
    compiled, plain = (_CountsPedestrians(build_planner("straight", None), flag) for flag in (True, False))
    warm_up(compiled, data, 0.5, seed=0)
    warm_up(plain, data, 0.5, seed=0)
    busiest = int(data.neighbour_mask.sum(axis=1).max())
    assert compiled.seen == [int(data.neighbour_mask[0].sum())] * WARMUP_PLANS + [busiest, busiest, 1, 1]
    assert compiled.warm_started == 2 and plain.warm_started == 0 and len(plain.seen) == WARMUP_PLANS


def test_replan_every_planner_and_its_record(setup: tuple[Path, Path], tmp_path: Path) -> None:
    windows, run = setup
    outs = []
    for name in PLANNERS:
        results = evaluate_navigation(_planner(name, run), windows, scenes=2, radius=0.5, seed=0, protocol="replan")
        out = tmp_path / name
        summary = write_navigation_evaluation(out, results)
        back = read_navigation_evaluation(out)
        assert back.config["protocol"] == summary.protocol == "replan" and not summary.closed_loop
        assert summary.plans == 2 * 20 and back.latency.num_rows == 40  # one plan per data step
        paths = back.rollouts["paths"]
        assert paths.shape == (2, 21, 2) and np.isfinite(paths).all()
        np.testing.assert_allclose(paths[:, 0], back.rollouts["start_states"][:, :2])
        # the first executed step is the first plan's first step; the rest were replanned
        np.testing.assert_allclose(paths[:, 1], back.rollouts["plans"][:, 0, :2], atol=1e-5)
        outs.append(out)
    assert read_navigation_evaluation(outs[0]).summary.goal_error_m < 1e-4  # the line still ends on the goal
    columns = " | ".join(f"{p} (replan)" for p in PLANNERS)
    assert navigation_table(outs).splitlines()[0] == f"| Metric | {columns} |"
    open_loop = evaluate_navigation(_planner("straight", run), windows, scenes=2, radius=0.5, seed=0)
    assert open_loop.summary.protocol == "open-loop" and planner_label(open_loop.summary) == "straight"
    with pytest.raises(ConfigError, match="`protocol` must be one of open-loop, replan"):
        evaluate_navigation(_planner("straight", run), windows, scenes=1, radius=0.5, seed=0, protocol="mpc")


def test_proposal_rule_is_recorded(setup: tuple[Path, Path], tmp_path: Path) -> None:
    windows, run = setup
    planner = _planner("imle-mppi", run, mppi=["proposals=best"])
    results = evaluate_navigation(planner, windows, scenes=2, radius=0.5, seed=0)
    summary = write_navigation_evaluation(tmp_path / "best", results)
    back = read_navigation_evaluation(tmp_path / "best")
    assert back.config["mppi_proposals"] == summary.mppi_proposals == "best"
    assert planner_label(summary) == "imle-mppi (MPPI from the best proposal)"
    mppi = evaluate_navigation(_planner("mppi", run), windows, scenes=1, radius=0.5, seed=0).summary
    assert mppi.mppi_proposals is None and planner_label(mppi) == "mppi"


def test_scene_options_start_at_rest_and_observe_next(setup: tuple[Path, Path]) -> None:
    windows, _ = setup
    recorded, rest = load_eval_scenes(windows, 3), load_eval_scenes(windows, 3, start="rest")
    assert (rest.ego_history[..., 2:] == 0).all() and np.abs(recorded.ego_history[:, -1, 2:]).sum() > 0
    np.testing.assert_array_equal(rest.ego_history[..., :2], np.repeat(recorded.ego_history[:, -1:, :2], 9, 1))
    assert load_eval_scenes(windows, 3, observe="next").observe_ahead == 1 and recorded.observe_ahead == 0
    straight = build_planner("straight", None)
    results = evaluate_navigation(straight, windows, scenes=3, radius=0.5, seed=0, start="rest", observe="next")
    assert (results.summary.start, results.summary.observe) == ("rest", "next")
    # from rest the first step's change of velocity is the line's whole speed
    speed = np.linalg.norm(recorded.goal - recorded.ego_history[:, -1, :2], axis=-1) / (20 * 0.4)
    np.testing.assert_allclose(results.metrics.smoothness_mps, speed, rtol=1e-4)
    assert planner_label(results.summary) == "straight (pedestrians seen at t + dt, start at rest)"
    with pytest.raises(ConfigError, match="`observe` must be one of current, next"):
        load_eval_scenes(windows, 1, observe="later")
    with pytest.raises(ConfigError, match="`start` must be one of recorded, rest"):
        load_eval_scenes(windows, 1, start="moving")
