from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from typer.testing import CliRunner

from imlectl.artifacts import read_table
from imlectl.cli import app
from imlectl.envs.maze2d import Maze2DEnv, free_cells, normalized_score, parse_layout
from imlectl.envs.maze2d.layouts import position_cells
from imlectl.evaluation.maze2d import evaluate_maze2d, track_waypoint
from imlectl.evaluation.results import START_CELLS_FILE, read_evaluation, start_cell_scores
from imlectl.evaluation.run import evaluate
from imlectl.evaluation.stats import mean_and_stderr
from imlectl.models.runtime import Runtime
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
    assert ev.summary.episodes == 3 == ev.episodes.num_rows == ev.latency.num_rows
    mean, se = mean_and_stderr(np.array(ev.episodes.column("score").to_pylist()))
    assert summary.score_mean == pytest.approx(mean) and summary.score_se == pytest.approx(se)
    assert ev.rollouts["plans"].shape == (3, 32, 6) and ev.rollouts["paths"].shape == (3, 301, 4)
    assert summary.latency_median_ms > 0


def test_standard_error() -> None:
    mean, se = mean_and_stderr(np.array([1.0, 2.0, 3.0, 4.0]))
    assert mean == 2.5 and se == pytest.approx(np.std([1, 2, 3, 4], ddof=1) / 2)


def test_layout_and_graph_are_recorded_and_keep_the_scores(tiny_run: Path, tmp_path: Path) -> None:
    runs = {}
    for layout, graph in (("channels-first", "eager"), ("channels-last", "eager")):
        out = tmp_path / layout
        evaluate(
            task="maze2d-umaze", planner="imle", checkpoint=tiny_run, episodes=2, seed=0, out=out,
            runtime=Runtime(graph=graph, layout=layout),
        )  # fmt: skip
        ev = read_evaluation(out)
        assert (ev.config["layout"], ev.config["graph"], ev.config["device"]) == (layout, graph, "cpu")
        runs[layout] = ev.episodes.column("score").to_pylist()
    assert runs["channels-first"] == pytest.approx(runs["channels-last"], abs=1e-6)


def test_position_cells_find_the_cell_every_reset_starts_in() -> None:
    grid = parse_layout("medium")
    cells = np.asarray(free_cells(grid))
    for offset in (-0.1, 0.0, 0.1):  # D4RL resets at a free cell + U(-0.1, 0.1)
        assert np.array_equal(position_cells(cells + offset), cells)
    # cell (r, c) spans qpos [r - 0.7, r + 0.3): its edges
    assert position_cells(np.array([[1.3 - 1e-9, 2.3], [0.3, 1.3 - 1e-9]])).tolist() == [[1, 3], [1, 1]]


def test_start_cell_scores_by_hand() -> None:
    episodes = pa.table(
        {
            "start_x": [3.05, 2.95, 1.02, 3.0],  # cells (3, 1), (3, 1), (1, 3), (3, 1)
            "start_y": [1.0, 0.92, 3.08, 1.1],
            "score": [-17.0, -17.0, 130.0, 40.0],
            "return": [0.0, 0.0, 203.0, 79.0],
        }
    )
    cells = start_cell_scores(episodes).to_pylist()
    assert [(c["start_row"], c["start_col"], c["episodes"], c["zero_return"]) for c in cells] == [
        (1, 3, 1, 0),
        (3, 1, 3, 2),
    ]
    assert cells[0]["score_mean"] == 130.0 and cells[0]["score_se"] == 0.0
    assert cells[1]["score_mean"] == pytest.approx(2.0)
    assert cells[1]["score_se"] == pytest.approx(np.std([-17, -17, 40], ddof=1) / np.sqrt(3))
    assert cells[1]["return_mean"] == pytest.approx(79 / 3)


def test_eval_and_report_give_the_score_by_start_cell(tiny_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "ev"
    args = ["eval", "--planner", "imle", "--task", "maze2d-umaze", "--checkpoint", str(tiny_run)]
    result = CliRunner().invoke(app, [*args, "--episodes", "6", "--seed", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    ev = read_evaluation(out)
    # no speed flag: the default rule chose, and said so (tests/conftest.py shows it no C++ compiler)
    rule = "default rule: graph eager, layout channels-first, dtype fp32; no C++ compiler"
    assert ev.config["chosen_by"].startswith(rule)
    assert "network: fp32, eager, channels-first on cpu (default rule" in result.output
    cells = read_table(out / START_CELLS_FILE).to_pylist()
    starts = np.stack([ev.episodes.column("start_x").to_numpy(), ev.episodes.column("start_y").to_numpy()], 1)
    expected = {tuple(cell) for cell in position_cells(starts).tolist()}
    assert {(c["start_row"], c["start_col"]) for c in cells} == expected
    assert sum(c["episodes"] for c in cells) == 6
    scores = ev.episodes.column("score").to_numpy()
    for cell in cells:
        keep = (position_cells(starts) == (cell["start_row"], cell["start_col"])).all(axis=1)
        assert cell["score_mean"] == pytest.approx(scores[keep].mean())
    assert "by start cell" in result.output
    assert all(f"({c['start_row']}, {c['start_col']})" in result.output for c in cells)

    report = CliRunner().invoke(app, ["report", "--in", str(out), "--out", str(tmp_path / "report")])
    assert report.exit_code == 0, report.output
    text = (tmp_path / "report" / "report.md").read_text()
    for cell in cells:
        row = f"| ({cell['start_row']}, {cell['start_col']}) | {cell['episodes']} | {cell['score_mean']:.1f} ± "
        assert row in text
    assert "(row 0 at the top; the goal cell outlined in the heat map):" in text
    heat_map = tmp_path / "report" / "00-maze2d-umaze-imle-start-cells.png"
    assert f"]({heat_map.name})" in text
    assert heat_map.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_multi_task_report_does_not_outline_a_goal_cell(tiny_run: Path, tmp_path: Path) -> None:
    from imlectl.reports.markdown import write_report

    out = tmp_path / "ev"
    evaluate(task="maze2d-umaze", planner="imle", checkpoint=tiny_run, episodes=2, seed=0, out=out, multi_task=True)
    text = write_report([out], tmp_path / "report").read_text()
    assert "By the maze cell the episode starts in (row 0 at the top; a random target per episode):" in text
    assert (tmp_path / "report" / "00-maze2d-umaze-imle-start-cells.png").is_file()
