from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from imlectl.artifacts import read_table
from imlectl.datasets.maze2d.window_cells import windows_by_start_cell
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.datasets.windows import (
    WindowOptions,
    WindowSet,
    build_windows,
    goal_exit_breaks,
    load_windows,
    segment_bounds,
)
from imlectl.envs.maze2d.layouts import goal_cell, parse_layout
from imlectl.errors import ConfigError, DataError


def _arrays(steps: int, terminals_at: tuple[int, ...] = ()) -> dict[str, np.ndarray]:
    terminals = np.zeros(steps, bool)
    terminals[list(terminals_at)] = True
    rng = np.random.default_rng(0)
    return {
        "observations": rng.normal(size=(steps, 4)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(steps, 2)).astype(np.float32),
        "rewards": np.ones(steps, np.float32),
        "terminals": terminals,
        "timeouts": np.zeros(steps, bool),
    }


def test_segments_split_after_terminal_steps() -> None:
    breaks = np.zeros(10, bool)
    breaks[[3, 9]] = True
    assert segment_bounds(10, breaks) == [(0, 4), (4, 10)]


def test_windows_stay_inside_segments_and_normalise_to_unit_range() -> None:
    options = WindowOptions(normalizer="limits", padding=False, split_at_goal_exit=False, termination_penalty=0.0)
    built = build_windows(_arrays(20, terminals_at=(9,)), "hopper-medium-v2", horizon=5, stride=1, options=options)
    assert built["starts"].tolist() == [0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15]
    assert built["rows"].min() == pytest.approx(-1) and built["rows"].max() == pytest.approx(1)
    # reward 1 everywhere: the return-to-go at a segment's start is (1 - 0.99^10) / 0.01
    assert built["return_to_go"][0] == pytest.approx((1 - 0.99**10) / 0.01)


def test_locomotion_defaults_pad_terminated_episodes_normalise_by_mean_and_std_and_penalise_the_end() -> None:
    arrays = _arrays(20, terminals_at=(9,))
    built = build_windows(arrays, "hopper-medium-v2", horizon=5, stride=1)
    assert built["options"] == WindowOptions.for_env("hopper-medium-v2")
    # the terminated first episode (steps 0-9) starts a window at each of its steps and is followed by 4 zero
    # rows; the second ends with the data (no terminal): windows inside it only, starting after the padding
    assert built["starts"].tolist() == list(range(10)) + [14 + k for k in range(6)]
    rows = np.concatenate([arrays["observations"], arrays["actions"]], axis=1)
    mean, std = rows.mean(axis=0), rows.std(axis=0)
    assert np.allclose(built["rows"][:10], (rows[:10] - mean) / std, atol=1e-5)
    assert np.allclose(built["rows"][10:14], -mean / std, atol=1e-5)  # raw zeros, normalised
    assert np.allclose(built["normalizer"].unnormalize(built["rows"][14:]), rows[10:], atol=1e-5)
    # Diffuser's ValueDataset: -100 added to the terminal step's reward, discounted to each window's start
    assert built["return_to_go"][9] == pytest.approx(1 - 100)
    assert built["return_to_go"][0] == pytest.approx((1 - 0.99**10) / 0.01 - 100 * 0.99**9)
    assert built["return_to_go"][10] == pytest.approx((1 - 0.99**10) / 0.01)


def test_maze2d_segments_end_where_the_ball_leaves_the_goal() -> None:
    goal = np.asarray(goal_cell(parse_layout("umaze")), np.float32)
    arrays = _arrays(12)
    arrays["observations"][:, :2] = goal + 2.0  # far from the goal ...
    arrays["observations"][3:6, :2] = goal + 0.1  # ... except steps 3-5: the ball leaves the goal after step 5
    assert goal_exit_breaks(arrays["observations"], "maze2d-umaze-v1").nonzero()[0].tolist() == [5]
    built = build_windows(arrays, "maze2d-umaze-v1", horizon=3, stride=1)
    assert built["num_segments"] == 2 and built["starts"].tolist() == [0, 1, 2, 3, 6, 7, 8, 9]
    unsplit = replace(WindowOptions.for_env("maze2d-umaze-v1"), split_at_goal_exit=False)
    assert build_windows(arrays, "maze2d-umaze-v1", horizon=3, stride=1, options=unsplit)["num_segments"] == 1


def test_window_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="`normalizer` must be one of limits, gaussian"):
        WindowOptions(normalizer="minmax", padding=False, split_at_goal_exit=False, termination_penalty=0.0)
    options = replace(WindowOptions.for_env("hopper-medium-v2"), split_at_goal_exit=True)
    with pytest.raises(ConfigError, match="`split_at_goal_exit` is for Maze2D data"):
        build_windows(_arrays(20), "hopper-medium-v2", horizon=5, stride=1, options=options)


def test_horizon_longer_than_every_segment_is_a_clear_error() -> None:
    with pytest.raises(DataError, match="`horizon` 50 is longer than every segment of the data \\(longest 20"):
        build_windows(_arrays(20), "hopper-medium-v2", horizon=50, stride=1)  # no terminal: nothing padded


def test_prepared_artifact_round_trips(umaze_windows: Path) -> None:
    windows = load_windows(umaze_windows)
    assert windows.horizon == 32 and windows.transition_dim == 6 and windows.condition_dim == 8
    index = read_table(umaze_windows / "index.parquet", required=("window_id", "start", "return_to_go"))
    assert index.num_rows == len(windows.starts)
    raw = windows.normalizer.unnormalize(windows.trajectories[:3])
    assert np.allclose(windows.normalizer.normalize(raw), windows.trajectories[:3], atol=1e-5)


def test_maze2d_windows_by_start_cell_count_the_windows_that_reach_the_goal() -> None:
    goal = np.asarray(goal_cell(parse_layout("umaze")), np.float32)  # (1, 1)
    positions = np.array([[3.0, 1.0], [2.0, 1.0], goal, [3.0, 3.0], [3.0, 3.1], [3.0, 3.2]], np.float32)
    rows = np.concatenate([positions, np.zeros((6, 4), np.float32)], axis=1)  # x, y, vx, vy, ax, ay
    normalizer = LimitsNormalizer.fit(rows)
    windows = WindowSet(normalizer.normalize(rows), np.array([0, 1, 3]), 3, 4, normalizer, "maze2d-umaze-v1")
    by_cell = {(r["row"], r["col"]): r for r in windows_by_start_cell(windows)}
    assert by_cell[(3, 1)] == {"row": 3, "col": 1, "windows": 1, "reach_goal": 1.0, "end_in_goal_cell": 1.0}
    assert by_cell[(2, 1)]["reach_goal"] == 1.0 and by_cell[(2, 1)]["end_in_goal_cell"] == 0.0
    assert by_cell[(3, 3)]["windows"] == 1 and by_cell[(3, 3)]["reach_goal"] == 0.0


def test_data_inspect_shows_maze2d_windows_by_start_cell(umaze_windows: Path) -> None:
    from typer.testing import CliRunner

    from imlectl.cli import app

    shown = CliRunner().invoke(app, ["data", "inspect", str(umaze_windows)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    expected = windows_by_start_cell(load_windows(umaze_windows))
    assert "windows by start cell" in shown.output and len(expected) >= 3
    for row in expected:
        assert f"({row['row']}, {row['col']})" in shown.output and f"{row['windows']:,}" in shown.output
