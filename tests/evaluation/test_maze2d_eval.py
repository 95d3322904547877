from pathlib import Path

import numpy as np
import pytest

from imlectl.envs.maze2d import Maze2DEnv, normalized_score
from imlectl.evaluation.maze2d import evaluate_maze2d, track_waypoint
from imlectl.evaluation.results import read_evaluation
from imlectl.evaluation.run import evaluate
from imlectl.evaluation.stats import mean_and_stderr
from imlectl.planners.base import Plan, PlanContext, PlanTimings
from imlectl.planners.registry import build_planner


class StayPlanner:
    """A plan that holds the start position: the tracker must then keep the ball still."""

    name = "stay"

    def plan(self, ctx: PlanContext, *, generator=None) -> Plan:
        traj = np.repeat(np.concatenate([ctx.observation[:, :2], np.zeros((1, 2)), np.zeros((1, 2))], 1)[:, None], 8, 1)
        return Plan(traj, traj[:, None], np.zeros((1, 1)), PlanTimings(0.0, 0.0, 0.0))

    def reset(self) -> None:
        pass


def test_tracker_is_diffusers_position_plus_velocity_error() -> None:
    state = np.array([1.0, 2.0, 0.5, -0.5])
    waypoint = np.array([1.5, 1.0, 0.0, 0.0])
    assert np.allclose(track_waypoint(state, waypoint), [0.5 - 0.5, -1.0 + 0.5])


def test_holding_still_away_from_the_goal_scores_zero_return() -> None:
    results = evaluate_maze2d(StayPlanner(), "umaze", episodes=3, seed=0)
    env = Maze2DEnv("umaze")
    for r in results:
        far = np.linalg.norm(r.start[:2] - env.target) > 1.0
        assert not far or r.total_return == 0.0
        assert r.path.shape == (301, 4)
        assert np.linalg.norm(r.path[-1, :2] - r.start[:2]) < 0.2
        assert r.score == pytest.approx(normalized_score("umaze", r.total_return))


def test_episodes_are_seeded(tiny_run: Path) -> None:
    planner = build_planner("imle", tiny_run)
    a = evaluate_maze2d(planner, "umaze", episodes=2, seed=3, multi_task=True)
    b = evaluate_maze2d(planner, "umaze", episodes=2, seed=3, multi_task=True)
    assert [r.total_return for r in a] == [r.total_return for r in b]
    assert np.array_equal(a[1].plan.trajectory, b[1].plan.trajectory)
    assert not np.array_equal(a[0].target, a[1].target)


def test_evaluation_artifact(tiny_run: Path, tmp_path: Path) -> None:
    summary = evaluate(
        task="maze2d-umaze", planner="imle", checkpoint=tiny_run, episodes=3, seed=0, out=tmp_path / "ev"
    )
    ev = read_evaluation(tmp_path / "ev")
    assert ev.summary["episodes"] == 3 == ev.episodes.num_rows == ev.latency.num_rows
    mean, se = mean_and_stderr(np.array(ev.episodes.column("score").to_pylist()))
    assert summary["score_mean"] == pytest.approx(mean) and summary["score_se"] == pytest.approx(se)
    assert ev.rollouts["plans"].shape == (3, 32, 6) and ev.rollouts["paths"].shape == (3, 301, 4)
    assert summary["latency_median_ms"] > 0


def test_standard_error() -> None:
    mean, se = mean_and_stderr(np.array([1.0, 2.0, 3.0, 4.0]))
    assert mean == 2.5 and se == pytest.approx(np.std([1, 2, 3, 4], ddof=1) / 2)


def test_layout_and_graph_are_recorded_and_keep_the_scores(tiny_run: Path, tmp_path: Path) -> None:
    runs = {}
    for layout, graph in (("channels-first", "frozen"), ("channels-last", "eager")):
        out = tmp_path / layout
        evaluate(
            task="maze2d-umaze", planner="imle", checkpoint=tiny_run, episodes=2, seed=0, out=out,
            graph=graph, layout=layout,
        )  # fmt: skip
        ev = read_evaluation(out)
        assert (ev.config["layout"], ev.config["graph"], ev.config["device"]) == (layout, graph, "cpu")
        runs[layout] = ev.episodes.column("score").to_pylist()
    assert runs["channels-first"] == pytest.approx(runs["channels-last"], abs=1e-6)
