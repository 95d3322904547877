"""Navigation from the CLI: the settings and refusals the pipeline test (tests/test_pipelines.py) leaves out."""

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import refused
from mcap.reader import make_reader
from nav_helpers import small_windows, tiny_nav_run

from imlectl.artifacts import file_sha256, read_manifest
from imlectl.cli import main


def _ok(*args: str) -> None:
    try:
        main(list(args))
    except SystemExit as exit_info:
        assert exit_info.code in (0, None)


def _error(capsys: pytest.CaptureFixture, *args: str) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    assert exit_info.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1
    return lines[0]


@pytest.mark.slow
def test_navigation_cli_settings_the_pipeline_leaves_out(
    tmp_path_factory, project_data: Path, tmp_path: Path, capsys
) -> None:
    """The chain itself (train, every planner, closed loop, report) runs once, in tests/test_pipelines.py; here
    the fastest network settings, the 50 Hz batch-8 closed loop, MCAP export and the refusals."""
    windows, run = small_windows(tmp_path_factory, project_data), tiny_nav_run(tmp_path_factory, project_data)
    common = ["--task", "ucy", "--data", str(windows), "--scenes", "3", "--threads", "1"]
    fast = tmp_path / "fast"  # the fastest settings on an AVX2 CPU: compiled network and cost, time-major, fp32
    _ok("eval", "--planner", "imle-mppi", "--checkpoint", str(run), *common, "--layout", "time-major",
        "--graph", "compiled", "--dtype", "fp32", "--out", str(fast))  # fmt: skip
    config = read_manifest(fast, "navigation-evaluation").config
    assert (config["dtype"], config["graph"], config["layout"]) == ("fp32", "compiled", "time-major")
    assert config["summary"]["protocol"] == "replan" and config["summary"]["plans"] == 3 * 20  # the default
    closed = tmp_path / "closed"
    _ok("eval", "--planner", "imle-mppi", "--checkpoint", str(run), *common[:4], "--scenes", "1",
        "--closed-loop", "--rate", "50", "--batch", "8", "--out", str(closed))  # fmt: skip
    summary = read_manifest(closed).config["summary"]
    assert summary["closed_loop"] and summary["batch"] == 8 and summary["plans"] > 1
    _ok("export", "mcap", "--in", str(fast), "--out", str(tmp_path / "scenes.mcap"))
    with open(tmp_path / "scenes.mcap", "rb") as handle:
        assert sum(1 for _ in make_reader(handle).iter_messages()) > 0
    capsys.readouterr()
    assert "--radius must be > 0" in _error(capsys, "eval", "--planner", "mppi", *common, "--radius", "-1",
                                            "--out", str(tmp_path / "x"))  # fmt: skip
    assert "--rate must be > 0" in _error(capsys, "eval", "--planner", "mppi", *common, "--closed-loop",
                                          "--rate", "0", "--out", str(tmp_path / "x"))  # fmt: skip
    assert "needs --data" in _error(capsys, "eval", "--planner", "mppi", "--task", "ucy", "--out", str(tmp_path / "x"))
    # mixed in a layout given other than time-major (none given: the default rule gives it time-major)
    assert "--layout time-major" in _error(capsys, "eval", "--planner", "imle", "--checkpoint", str(run), *common,
                                           "--dtype", "mixed", "--layout", "channels-first",
                                           "--out", str(tmp_path / "x"))  # fmt: skip


def test_cost_weights_from_the_cli(tmp_path_factory, project_data: Path, tmp_path: Path, capsys) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    common = ["eval", "--planner", "mppi", "--task", "ucy", "--data", str(windows), "--scenes", "2", "--threads", "1"]
    _ok(*common, "--out", str(tmp_path / "default"))
    _ok(*common, "--cost", "clearance_weight=0", "--cost", "cbf_weight=0", "--out", str(tmp_path / "blind"))
    default, blind = (read_manifest(tmp_path / n, "navigation-evaluation").config for n in ("default", "blind"))
    assert default["cost"]["clearance_weight"] == 100.0 and default["cost"]["cbf_weight"] == 1.0
    assert blind["cost"]["clearance_weight"] == 0.0 and blind["cost"]["cbf_weight"] == 0.0
    assert blind["cost"]["goal_weight"] == default["cost"]["goal_weight"]
    # without the safety terms MPPI heads for the goal: its paths change
    assert blind["summary"]["goal_error_m"] != default["summary"]["goal_error_m"]
    capsys.readouterr()
    assert "clearance_weight" in _error(capsys, *common, "--cost", "clearance=1", "--out", str(tmp_path / "x"))
    assert "not a number" in _error(capsys, *common, "--cost", "cbf_weight=high", "--out", str(tmp_path / "x"))
    maze = ["eval", "--planner", "imle", "--task", "maze2d-umaze", "--cost", "cbf_weight=1", "--out", str(tmp_path)]
    assert "--task ucy" in _error(capsys, *maze)


def test_mppi_settings_from_the_cli(tmp_path_factory, project_data: Path, tmp_path: Path, capsys) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    common = ["--task", "ucy", "--data", str(windows), "--scenes", "2", "--threads", "1"]
    mppi = ["eval", "--planner", "mppi", *common]
    _ok(*mppi, "--out", str(tmp_path / "white"))
    _ok(*mppi, "--mppi", "noise_knots=4", "--mppi", "noise_sigma=0.3", "--out", str(tmp_path / "knots"))
    white, knots = (read_manifest(tmp_path / n, "navigation-evaluation").config for n in ("white", "knots"))
    assert white["mppi"]["noise_knots"] == 0 and white["mppi"]["noise_sigma"] == 0.1
    assert white["mppi"]["proposals"] is None and white["mppi_proposals"] is None  # one nominal, no proposals
    assert knots["mppi"]["noise_knots"] == 4 and knots["mppi"]["noise_sigma"] == 0.3
    assert knots["summary"]["jerk_mps3"] < white["summary"]["jerk_mps3"]  # low-frequency noise: smoother plans
    capsys.readouterr()
    out = ["--out", str(tmp_path / "x")]
    assert "noise_knots" in _error(capsys, *mppi, "--mppi", "knots=4", *out)
    assert "not an integer" in _error(capsys, *mppi, "--mppi", "noise_knots=2.5", *out)
    assert "at least 2" in _error(capsys, *mppi, "--mppi", "noise_knots=1", *out)
    assert "--candidates" in _error(capsys, *mppi, "--mppi", "num_samples=8", *out)
    assert "has none" in _error(capsys, "eval", "--planner", "straight", *common, "--mppi", "iterations=2", *out)
    assert "--planner mppi refines no proposals" in _error(capsys, *mppi, "--mppi", "proposals=joint", *out)
    imle_mppi = ["eval", "--planner", "imle-mppi", "--checkpoint", str(tiny_nav_run(tmp_path_factory, project_data))]
    _ok(*imle_mppi, *common, "--mppi", "proposals=joint", "--out", str(tmp_path / "joint"))
    joint = read_manifest(tmp_path / "joint", "navigation-evaluation").config
    assert joint["mppi"]["proposals"] == joint["mppi_proposals"] == joint["summary"]["mppi_proposals"] == "joint"
    capsys.readouterr()
    bad = "mppi.proposals must be one of per-proposal, joint, best, got 'mean'"
    assert bad in _error(capsys, *imle_mppi, *common, "--mppi", "proposals=mean", *out)


def test_pedestrian_rule_from_the_cli(tmp_path_factory, project_data: Path, tmp_path: Path, capsys) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    common = ["eval", "--planner", "straight", "--task", "ucy", "--data", str(windows), "--scenes", "4"]
    _ok(*common, "--pedestrians", "full-track", "--out", str(tmp_path / "full"))
    config = read_manifest(tmp_path / "full", "navigation-evaluation").config
    assert config["pedestrians"] == "full-track" and config["summary"]["pedestrians"] == "full-track"
    capsys.readouterr()
    assert "--pedestrians must be one of present, full-track" in _error(
        capsys, *common, "--pedestrians", "all", "--out", str(tmp_path / "x")
    )
    maze = ["eval", "--planner", "imle", "--task", "maze2d-umaze", "--pedestrians", "full-track"]
    maze += ["--out", str(tmp_path)]
    assert "--pedestrians is a navigation (--task ucy) option; --task maze2d-umaze does not take it" in _error(
        capsys, *maze
    )


def test_protocol_from_the_cli(tmp_path_factory, project_data: Path, tmp_path: Path, capsys) -> None:
    from imlectl.datasets.eth_ucy.config import build_config
    from imlectl.datasets.eth_ucy.prepare import prepare_eth_ucy

    windows = small_windows(tmp_path_factory, project_data)
    common = ["eval", "--planner", "straight", "--task", "ucy", "--data", str(windows), "--scenes", "2"]
    _ok(*common, "--protocol", "replan", "--observe", "next", "--start", "rest", "--out", str(tmp_path / "replan"))
    config = read_manifest(tmp_path / "replan", "navigation-evaluation").config
    assert config["protocol"] == config["summary"]["protocol"] == "replan" and config["summary"]["plans"] == 40
    assert (config["observe"], config["start"]) == (config["summary"]["observe"], config["summary"]["start"])
    assert (config["observe"], config["start"]) == ("next", "rest")
    capsys.readouterr()
    out = ["--out", str(tmp_path / "x")]
    unknown = _error(capsys, *common, "--protocol", "mpc", *out)
    assert "--protocol must be one of open-loop, replan, got 'mpc'" in unknown
    assert "cannot be combined with --protocol replan" in _error(
        capsys, *common, "--protocol", "replan", "--closed-loop", "--rate", "5", *out
    )
    maze = ["eval", "--planner", "imle", "--task", "maze2d-umaze", "--protocol", "replan", *out]
    assert "--protocol is a navigation (--task ucy) option" in _error(capsys, *maze)
    assert "--observe must be one of current, next" in _error(capsys, *common, "--observe", "later", *out)
    # a checkpoint whose horizon (H 20, 8 s) is longer than the scenes (H 10, 4 s)
    short = tmp_path / "short-windows"
    config = build_config(
        "nav-h20", train_scenes=("eth",), test_scenes=("zara1",), eval_scenes=2, max_neighbours=6, horizon=10
    )
    prepare_eth_ucy(project_data / "eth_ucy", short, config, seed=0, preset="nav-h20")
    run = tiny_nav_run(tmp_path_factory, project_data)
    capsys.readouterr()
    line = _error(capsys, "eval", "--planner", "imle", "--checkpoint", str(run), "--task", "ucy", "--data", str(short),
                  "--scenes", "2", "--protocol", "replan", *out)  # fmt: skip
    assert "trained for H 20 at dt 0.4 s, the scenes have H 10 at dt 0.4 s" in line


def _edited_windows(
    windows: Path, out: Path, arrays: dict[str, Callable[[np.ndarray], np.ndarray]], **config: object
) -> Path:
    """A copy of a windows artifact with arrays of windows.hdf5 and manifest config entries changed, its checksum
    updated (a consistent artifact, not a damaged one)."""
    shutil.copytree(windows, out)
    with h5py.File(out / "windows.hdf5", "r+") as handle:
        for name, edit in arrays.items():
            handle[name][...] = edit(handle[name][...])
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"] |= config
    manifest["files"]["windows.hdf5"] = file_sha256(out / "windows.hdf5")
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def test_scenes_left_without_pedestrians_and_a_horizon_past_the_scenes(
    tmp_path_factory, project_data: Path, tmp_path: Path, capsys
) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    common = ["eval", "--planner", "straight", "--task", "ucy", "--scenes", "2", "--out", str(tmp_path / "x")]

    def first_step_missing(mask: np.ndarray) -> np.ndarray:
        mask[:, :, 0] = False  # nobody is recorded at step 1: full-track keeps no one
        return mask

    gaps = _edited_windows(windows, tmp_path / "gaps", {"neighbours/future_mask": first_step_missing})
    refused(capsys, "no pedestrian is left in the 2 scene(s) under --pedestrians full-track",
            *common, "--data", str(gaps), "--pedestrians", "full-track")  # fmt: skip
    _ok(*common[:-1], str(tmp_path / "present"), "--data", str(gaps))  # everyone is still present at the start
    capsys.readouterr()
    longer = _edited_windows(windows, tmp_path / "longer", {}, horizon=30)
    refused(capsys, "horizon H 30 is longer than the scenes: their pedestrians are recorded for 20 future steps",
            *common, "--data", str(longer))  # fmt: skip
    assert not (tmp_path / "x").exists()
