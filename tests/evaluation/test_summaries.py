"""The typed evaluation summaries: written as the rows they always were, read back typed, older rows filled in."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from imlectl.artifacts import read_table
from imlectl.errors import ArtifactError
from imlectl.evaluation.locomotion import LocomotionEpisode, write_locomotion_evaluation
from imlectl.evaluation.maze2d import EpisodeResult
from imlectl.evaluation.nav_metrics import COLLISION_RADII_M
from imlectl.evaluation.results import read_evaluation, write_maze2d_evaluation
from imlectl.evaluation.summaries import LocomotionSummary, Maze2DSummary, NavigationSummary
from imlectl.planners.base import Plan, PlanTimings

# The summary columns in the order the writers wrote them before the summaries were typed
MAZE2D_COLUMNS = [
    "task", "planner", "episodes", "score_mean", "score_se", "return_mean", "return_se", "latency_median_ms",
    "latency_p95_ms", "threads",
]  # fmt: skip
LOCOMOTION_COLUMNS = [*MAZE2D_COLUMNS[:-1], "steps_mean", "plans", "threads"]
NAVIGATION_COLUMNS = [
    "task", "planner", "radius_m", "scenes", "batch", "protocol", "closed_loop", "pedestrians", "observe", "start",
    "mppi_proposals", "neighbours", "eval_filter", "scenes_without_pedestrians", "collision_rate",
    "collision_rate_0p5m", "collision_rate_0p7m", "goal_error_m", "goal_error_m_se", "smoothness_mps",
    "smoothness_mps_se", "jerk_mps3", "jerk_mps3_se", "plans", "plans_per_s", "latency_median_ms", "latency_p95_ms",
    "latency_p99_ms", "generate_ms", "refine_ms", "select_ms", "rate_hz", "deadline_misses", "achieved_rate_hz",
    "threads",
]  # fmt: skip
# A navigation row as the first navigation evaluations wrote it, before the scene options and protocols
FIRST_NAVIGATION_ROW = {
    "task": "ucy", "planner": "imle-mppi", "radius_m": 0.5, "scenes": 2, "batch": 8, "closed_loop": True,
    "collision_rate": 0.5, "collision_rate_0p5m": 0.5, "collision_rate_0p7m": 1.0, "goal_error_m": 0.25,
    "goal_error_m_se": 0.05, "smoothness_mps": 0.1, "smoothness_mps_se": 0.01, "jerk_mps3": 2.0, "jerk_mps3_se": 0.2,
    "plans": 80, "plans_per_s": 40.0, "latency_median_ms": 20.0, "latency_p95_ms": 30.0, "latency_p99_ms": 35.0,
    "generate_ms": 5.0, "refine_ms": 12.0, "select_ms": 1.0, "rate_hz": 5.0, "deadline_misses": 3,
    "achieved_rate_hz": 4.6, "threads": 1,
}  # fmt: skip


def _plan(rng: np.random.Generator, dims: int, ms: tuple[float, float, float]) -> Plan:
    trajectory = rng.normal(size=(1, 8, dims)).astype(np.float32)
    return Plan(trajectory, trajectory[:, None].repeat(2, 1), np.zeros((1, 2)), PlanTimings(*ms))


def _written_row(out: Path) -> tuple[list[str], dict, dict]:
    """The summary.parquet columns, its row, and the manifest's summary of an artifact."""
    table = read_table(out / "summary.parquet")
    manifest = json.loads((out / "manifest.json").read_text())
    return table.column_names, table.to_pylist()[0], manifest["config"]["summary"]


def test_the_field_order_is_the_column_order_written_before() -> None:
    assert [f.name for f in fields(Maze2DSummary)] == MAZE2D_COLUMNS
    assert [f.name for f in fields(LocomotionSummary)] == LOCOMOTION_COLUMNS
    assert [f.name for f in fields(NavigationSummary)] == NAVIGATION_COLUMNS
    # one column per collision radius the metrics report beside the cost's
    tags = [f"collision_rate_{r:.1f}m".replace(".", "p") for r in COLLISION_RADII_M]
    assert [name for name in NAVIGATION_COLUMNS if name.startswith("collision_rate_")] == tags


def test_maze2d_summary_is_written_as_its_row_and_read_back_typed(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    results = [
        EpisodeResult(i, rng.normal(size=4), rng.normal(size=2), float(i), 10.0 * i, _plan(rng, 6, (1.0 + i, 2, 0.5)),
                      rng.normal(size=(5, 4)))
        for i in range(3)
    ]  # fmt: skip
    config = {"task": "maze2d-umaze", "planner": "imle", "checkpoint": "run", "checkpoint_step": 3, "episodes": 3}
    summary = write_maze2d_evaluation(tmp_path / "ev", results, config | {"multi_task": False, "threads": 2}, [])
    assert isinstance(summary, Maze2DSummary)
    assert (summary.episodes, summary.score_mean, summary.return_mean, summary.threads) == (3, 10.0, 1.0, 2)
    assert summary.latency_median_ms == 4.5  # plan totals 3.5, 4.5, 5.5
    columns, row, in_manifest = _written_row(tmp_path / "ev")
    assert columns == MAZE2D_COLUMNS and row == in_manifest == summary.row()
    back = read_evaluation(tmp_path / "ev")
    assert back.summary == summary and isinstance(back.summary, Maze2DSummary)


def test_locomotion_summary_is_written_as_its_row_and_read_back_typed(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    results = [
        LocomotionEpisode(i, float(i), 5.0 * i, 3 + i, bool(i), _plan(rng, 14, (1, 2, 0.5)),
                          np.tile([1.0, 2.0, 0.5, 3.5], (3 + i, 1)), rng.normal(size=(4 + i, 11)).astype(np.float32))
        for i in range(2)
    ]  # fmt: skip
    config = {"task": "hopper", "planner": "diffuser", "checkpoint": "run", "checkpoint_step": 3, "threads": 1}
    summary = write_locomotion_evaluation(tmp_path / "ev", results, config | {"dataset": "hopper-medium-v2"}, [])
    assert isinstance(summary, LocomotionSummary)
    assert (summary.plans, summary.steps_mean, summary.score_mean, summary.latency_p95_ms) == (7, 3.5, 2.5, 3.5)
    columns, row, in_manifest = _written_row(tmp_path / "ev")
    assert columns == LOCOMOTION_COLUMNS and row == in_manifest == summary.row()
    back = read_evaluation(tmp_path / "ev")
    assert back.summary == summary and isinstance(back.summary, LocomotionSummary)


def test_an_older_navigation_row_reads_with_the_defaults_it_ran_under() -> None:
    closed = NavigationSummary.from_row(FIRST_NAVIGATION_ROW)
    assert closed.protocol == "closed-loop"  # from closed_loop: the only protocols then were open and closed loop
    assert (closed.pedestrians, closed.observe, closed.start) == ("present", "current", "recorded")
    assert (closed.neighbours, closed.eval_filter, closed.mppi_proposals) == ("capped", "clear-start", None)
    assert closed.scenes_without_pedestrians is None  # not recorded then
    assert closed.achieved_rate_hz == 4.6 and closed.collision_rate_0p7m == 1.0
    assert NavigationSummary.from_row(FIRST_NAVIGATION_ROW | {"closed_loop": False}).protocol == "open-loop"
    # a column no field names (a later writer's) is passed over; a row's own protocol is kept
    later = NavigationSummary.from_row(FIRST_NAVIGATION_ROW | {"protocol": "replan", "something_new": 1})
    assert later.protocol == "replan" and "something_new" not in later.row()
    assert NavigationSummary.from_row(later.row()) == later


def test_a_row_without_a_required_column_is_an_artifact_error() -> None:
    row = {k: v for k, v in FIRST_NAVIGATION_ROW.items() if k not in ("goal_error_m", "threads")}
    with pytest.raises(ArtifactError, match="somewhere: the NavigationSummary lacks goal_error_m, threads"):
        NavigationSummary.from_row(row, "somewhere")
    with pytest.raises(ArtifactError, match="the Maze2DSummary lacks episodes"):
        Maze2DSummary.from_row({"task": "maze2d-umaze", "planner": "imle"})
