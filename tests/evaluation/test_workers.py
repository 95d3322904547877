"""`imlectl eval --workers N`: episodes and scenes split over spawned processes give the artifact of one process
(timings aside); a worker's failure is one error; bad values are refused."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import worker_shares as shares
from conftest import refused
from eval_helpers import assert_same_results
from nav_helpers import small_windows, tiny_nav_run
from typer.testing import CliRunner

from imlectl.cli import app
from imlectl.errors import ConfigError
from imlectl.evaluation.workers import WorkerError, run_in_workers


def test_workers_share_the_episodes_and_results_come_back_in_order() -> None:
    ticks = []
    results = run_in_workers(shares.build, shares.echo, 5, workers=2, seed=0, progress=ticks.append)
    assert [episode for episode, _ in results] == [0, 1, 2, 3, 4]
    pids = [pid for _, pid in results]
    assert pids[0] == pids[2] == pids[4] != pids[1] == pids[3] != os.getpid()  # episode i on worker i mod 2
    assert sum(ticks) == 5


def test_a_worker_error_is_one_error_naming_the_worker() -> None:
    with pytest.raises(WorkerError, match=r"^evaluation worker 2 of 2 failed: ValueError: episode 3 is bad \("):
        run_in_workers(shares.build, shares.fail_on_three, 4, workers=2, seed=0)
    with pytest.raises(WorkerError, match="worker 2 of 2 died with exit code 3"):
        run_in_workers(shares.build, shares.die, 4, workers=2, seed=0)
    # one episode: one worker started
    with pytest.raises(ConfigError, match="^no such scene$"):  # a user's error stays itself
        run_in_workers(shares.build, shares.refuse, 1, workers=2, seed=0)
    with pytest.raises(WorkerError, match="worker 1 of 2 exited without sending its results"):
        run_in_workers(shares.build, shares.exit_quietly, 1, workers=2, seed=0)


def _eval(out: Path, *args: str) -> None:
    result = CliRunner().invoke(app, ["eval", *args, "--out", str(out)])
    assert result.exit_code == 0, result.output


def test_maze2d_episodes_on_two_workers_are_those_of_one(tiny_run: Path, tmp_path: Path) -> None:
    args = ["--task", "maze2d-umaze", "--planner", "imle", "--checkpoint", str(tiny_run), "--episodes", "5"]
    for workers in (1, 2):
        _eval(tmp_path / str(workers), *args, "--multi-task", "--seed", "4", "--workers", str(workers))
    assert_same_results(tmp_path / "1", tmp_path / "2")


def test_ucy_scenes_on_two_workers_are_those_of_one(
    tmp_path_factory: pytest.TempPathFactory, project_data: Path, tmp_path: Path
) -> None:
    windows, run = small_windows(tmp_path_factory, project_data), tiny_nav_run(tmp_path_factory, project_data)
    args = ["--task", "ucy", "--planner", "imle-mppi", "--checkpoint", str(run), "--data", str(windows)]
    for workers in (1, 2):
        _eval(tmp_path / str(workers), *args, "--scenes", "5", "--seed", "2", "--workers", str(workers))
    assert_same_results(tmp_path / "1", tmp_path / "2")


def test_bad_workers_are_refused(capsys: pytest.CaptureFixture, tiny_run: Path, tmp_path: Path) -> None:
    maze = ["eval", "--task", "maze2d-umaze", "--planner", "imle", "--checkpoint", str(tiny_run)]
    refused(capsys, "--workers must be >= 1, got 0", *maze, "--workers", "0", "--out", str(tmp_path / "a"))
    ucy = ["eval", "--task", "ucy", "--planner", "straight", "--data", str(tmp_path), "--closed-loop", "--rate", "5"]
    refused(capsys, "run it with --workers 1", *ucy, "--workers", "2", "--out", str(tmp_path / "b"))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
