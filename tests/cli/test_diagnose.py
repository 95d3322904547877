"""`imlectl diagnose` on tiny Maze2D, locomotion and navigation runs: the metrics by hand, the artifact, n/a where a
quantity does not apply, and one clear error line for bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import TINY
from nav_helpers import small_windows, tiny_nav_run

from imlectl.artifacts import read_manifest, read_table
from imlectl.cli import main
from imlectl.config import resolve_preset
from imlectl.control.reward_weights import WeightConfig
from imlectl.control.weights_artifact import read_weights, write_weights
from imlectl.datasets.eth_ucy.windows import read_nav_windows
from imlectl.datasets.windows import load_windows, prepare_d4rl_windows
from imlectl.diagnostics.generator import (
    PLOT_FILE,
    TABLE_FILE,
    candidate_metrics,
    largest_step,
    path_spread,
    prepare_diagnosis,
    run_diagnosis,
)
from imlectl.training.run import train_model


def _diagnose(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of `imlectl diagnose ARGS`."""
    with pytest.raises(SystemExit) as exit_info:
        main(["diagnose", *args])
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exit_info.value.code, captured.out, captured.err


def _summary(out: Path) -> dict[str, dict]:
    return {row["quantity"]: row for row in read_manifest(out, "diagnostics").config["summary"]}


def test_candidate_metrics_by_hand() -> None:
    # one window, K = 2, H = 3, D = 3 (observation 1, action 2); candidate 0 is the window itself
    target = np.zeros((1, 3, 3))
    candidates = np.zeros((1, 2, 3, 3))
    candidates[0, 1, 0, 1:] = (2.0, 0.0)  # candidate 1's first action
    candidates[0, 1, 1, 0] = 3.0  # candidate 1's first planned observation
    metrics = candidate_metrics(candidates, target, action_start=1, step_stop=1)
    assert metrics["first_action_std"] == pytest.approx([0.5])  # per dimension std 1 and 0
    assert metrics["first_step_std"] == pytest.approx([1.5])
    assert metrics["first_action_error"] == pytest.approx([2.0])  # (0 + 4) / 2
    assert metrics["min_of_k_mse"] == pytest.approx([0.0])  # the window is one of the candidates
    same = candidate_metrics(np.repeat(candidates[:, 1:], 4, axis=1), target, action_start=1, step_stop=None)
    assert same["first_action_std"] == pytest.approx([0.0]) and same["first_step_std"] is None
    assert same["first_action_error"] == pytest.approx([4.0])
    assert same["min_of_k_mse"] == pytest.approx([(4.0 + 9.0) / 9])


def test_path_spread_by_hand() -> None:
    # one window, K = 2 candidates at +-1 m/s sideways for H = 4 steps of 0.5 s: positions +-0.5 t, std 0.5 t
    controls = np.zeros((1, 2, 4, 2))
    controls[0, 0, :, 1], controls[0, 1, :, 1] = 1.0, -1.0
    middle, end = path_spread(controls, dt_s=0.5)
    assert middle == pytest.approx([1.0]) and end == pytest.approx([2.0])  # after steps 2 and 4
    assert path_spread(np.repeat(controls[:, :1], 3, axis=1), dt_s=0.5)[1] == pytest.approx([0.0])


def test_largest_step_by_hand() -> None:
    positions = np.array([[[0.0, 0.0], [0.3, 0.4], [0.3, 0.5]], [[1.0, 1.0], [1.0, 1.0], [1.0, 0.0]]])
    assert largest_step(positions) == pytest.approx([0.5, 1.0])


def test_maze2d(capsys, tiny_run: Path, umaze_windows: Path, tmp_path: Path) -> None:
    weights = write_weights(umaze_windows, tmp_path / "weights", WeightConfig(scheme="exp", clip=(0.1, 3.0)))
    out = tmp_path / "diag"
    args = ["--checkpoint", str(tiny_run), "--data", str(umaze_windows), "--weights", str(weights)]
    code, stdout, _ = _diagnose(capsys, *args, "--windows", "12", "--candidates", "4", "--out", str(out))
    assert code == 0
    assert {p.name for p in out.iterdir()} == {TABLE_FILE, PLOT_FILE, "manifest.json"}
    assert (out / PLOT_FILE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = read_table(out / TABLE_FILE).to_pylist()
    starts = [r for r in rows if r["group"] == "episode-start"]
    # the data is split where the ball leaves the goal: 9 segments, each with an episode-start window
    assert len(starts) == 9 and starts[0]["window_id"] == 0 and all(r["episode_step"] == 0 for r in starts)
    assert len(rows) == 9 + 12 and all(r["episode_step"] > 0 for r in rows if r["group"] == "other")
    for name in ("first_action_std", "first_step_std", "first_action_error", "min_of_k_mse", "plan_max_step"):
        assert all(np.isfinite(r[name]) and r[name] >= 0 for r in rows), name
    assert any(r["first_action_std"] > 0 for r in rows)  # 4 candidates of a trained-from-noise model differ
    _check_data_steps(rows, umaze_windows)
    ids, values, _, weights_manifest = read_weights(weights)
    by_id = dict(zip(ids.tolist(), values.tolist(), strict=True))
    assert all(r["weight"] == pytest.approx(by_id[r["window_id"]]) for r in rows)
    summary = _summary(out)
    for steps, mean in weights_manifest.config["weight_by_episode_step"].items():
        assert summary[f"mean weight, episode step {steps}"]["value"] == pytest.approx(mean)
    largest = summary["largest per-step displacement, data windows"]["value"]
    assert largest == pytest.approx(max(r["data_max_step"] for r in rows))
    assert summary["first-action error, episode-start windows"]["windows"] == 9
    assert summary["path spread over K"]["value"] is None
    assert "first-action std over K" in stdout and stdout.count("n/a") == 2  # value and note of: path spread


def _check_data_steps(rows: list[dict], windows: Path) -> None:
    """Each row's data_max_step equals its window's largest step, by hand from the windows artifact."""
    data = load_windows(windows)
    for r in rows:
        start = data.starts[r["window_id"]]
        raw = data.normalizer.unnormalize(data.trajectories[start : start + data.horizon])
        assert r["data_max_step"] == pytest.approx(np.linalg.norm(np.diff(raw[:, :2], axis=0), axis=1).max(), 1e-5)


def test_maze2d_on_held_out_data(capsys, tiny_run: Path, tmp_path: Path) -> None:
    from imlectl.datasets.maze2d.generate import write_maze2d_dataset

    raw = write_maze2d_dataset(tmp_path / "raw", "umaze", 3000, seed=1)  # the run's data has seed 0
    windows = prepare_d4rl_windows(raw, tmp_path / "windows", horizon=32, stride=4)
    out = tmp_path / "diag"
    args = ["--checkpoint", str(tiny_run), "--data", str(windows), "--windows", "8", "--candidates", "2"]
    code, _, _ = _diagnose(capsys, *args, "--out", str(out))
    assert code == 0
    assert (
        read_manifest(out).config["reference"] == "other windows than the run's (held out if made from other raw data)"
    )
    rows = read_table(out / TABLE_FILE).to_pylist()
    _check_data_steps(rows, windows)  # the windows moved into the run's normalised space and back, unchanged
    assert all(np.isfinite(r["min_of_k_mse"]) for r in rows)


def test_one_candidate_has_no_spread(capsys, tiny_run: Path, umaze_windows: Path) -> None:
    args = ["--checkpoint", str(tiny_run), "--data", str(umaze_windows), "--windows", "5"]
    code, stdout, stderr = _diagnose(capsys, *args)  # the preset's plan.num_candidates: 1
    assert code == 0
    assert "warning: one candidate per window" in stderr
    assert "K = 1" in stdout and stdout.count("n/a") == 4  # value and note of: weight by step, path spread


def test_the_same_seed_gives_the_same_table(tiny_run: Path, umaze_windows: Path) -> None:
    tables = [
        run_diagnosis(prepare_diagnosis(tiny_run, umaze_windows, seed=seed, windows=4, candidates=3))["table"]
        for seed in (5, 5, 6)
    ]
    assert tables[0] == tables[1]
    assert tables[0]["first_action_std"] != tables[2]["first_action_std"]


@pytest.fixture(scope="module")
def hopper(project_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """3,000 steps of the TQC hopper (3 falls or timeouts: 4 episodes), its windows and a tiny IMLE run."""
    from imlectl.datasets.loco import write_loco_dataset

    root = tmp_path_factory.mktemp("diagnose-hopper")
    raw = write_loco_dataset(root / "raw", "hopper", "expert", project_data / "policies", 3000, seed=0)
    windows = prepare_d4rl_windows(raw, root / "windows", horizon=32, stride=2)
    train_model(windows, root / "imle", resolve_preset("loco-hopper", TINY), seed=0)
    return {"windows": windows, "imle": root / "imle"}


def test_locomotion(capsys, hopper: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "diag"
    args = ["--checkpoint", str(hopper["imle"]), "--data", str(hopper["windows"]), "--windows", "6"]
    code, stdout, _ = _diagnose(capsys, *args, "--out", str(out), "--seed", "3")
    assert code == 0
    rows = read_table(out / TABLE_FILE).to_pylist()
    index = read_table(hopper["windows"] / "index.parquet").to_pandas()
    first_of_segment = index.groupby("segment").window_id.min().tolist()
    assert sorted(r["window_id"] for r in rows if r["group"] == "episode-start") == first_of_segment
    assert len(first_of_segment) == 4 and sum(r["group"] == "other" for r in rows) == 6
    config = read_manifest(out).config
    assert (config["domain"], config["num_candidates"]) == ("locomotion", 64)  # the loco-hopper preset's K
    assert all(np.isfinite(r["first_step_std"]) and r["plan_max_step"] is None for r in rows)
    summary = _summary(out)
    assert summary["largest per-step displacement"]["value"] is None
    assert summary["first-action error, episode-start windows"]["windows"] == 4
    assert np.isfinite(summary["first-action error, later windows"]["value"])
    assert stdout.count("n/a") == 6  # value and note of: weight by step (no --weights), displacement, path spread


def test_navigation(capsys, tmp_path_factory: pytest.TempPathFactory, project_data: Path, tmp_path: Path) -> None:
    run, windows = tiny_nav_run(tmp_path_factory, project_data), small_windows(tmp_path_factory, project_data)
    out = tmp_path / "diag"
    args = ["--checkpoint", str(run), "--data", str(windows), "--windows", "4", "--candidates", "8"]
    code, stdout, _ = _diagnose(capsys, *args, "--out", str(out))
    assert code == 0
    rows = read_table(out / TABLE_FILE).to_pylist()
    test_ids = set(read_nav_windows(windows, "test")[1].window_id.tolist())
    assert len(rows) == 4 and all(r["group"] == "test" and r["window_id"] in test_ids for r in rows)
    assert all(r["first_step_std"] is None and r["episode_step"] is None for r in rows)
    assert all(np.isfinite(r["first_action_std"]) and np.isfinite(r["min_of_k_mse"]) for r in rows)
    summary = _summary(out)
    for quantity in ("first-planned-step std over K", "first-action error, episode-start windows"):
        assert summary[quantity]["value"] is None
    assert summary["min-of-K MSE to the windows"]["note"] == "held-out windows (the test split)"
    for where, column in (("mid-horizon", "path_spread_mid_m"), ("last step", "path_spread_end_m")):
        assert summary[f"path spread over K, {where}"]["value"] == pytest.approx(np.mean([r[column] for r in rows]))
        assert all(r[column] > 0 for r in rows)  # random-ish weights: the candidates differ
    assert stdout.count("n/a") == 8  # value and note of: first planned step, episode starts, weights, displacement

    code, _, stderr = _diagnose(capsys, *args, "--weights", str(tmp_path))
    assert code == 2 and stderr.strip().splitlines() == [
        "error: --weights: navigation windows have no episode steps to weigh by; leave it out"
    ]


def test_bad_input_is_one_error_line(
    capsys, tmp_path_factory, project_data: Path, tiny_run: Path, umaze_raw: Path, umaze_windows: Path, tmp_path: Path
) -> None:
    short = prepare_d4rl_windows(umaze_raw, tmp_path / "short", horizon=16, stride=8)
    other_weights = write_weights(short, tmp_path / "other-weights", WeightConfig(scheme="none"))
    cases = {
        "weights of other windows than": ["--data", str(umaze_windows), "--weights", str(other_weights)],
        "windows have horizon 16, preset maze2d-umaze needs 32": ["--data", str(short)],
        "expected an artifact of kind windows, found kind 'eth-ucy-windows'": [
            "--data",
            str(small_windows(tmp_path_factory, project_data)),
        ],
        "--windows must be > 0, got 0": ["--data", str(umaze_windows), "--windows", "0"],
        "expected an artifact of kind weights": ["--data", str(umaze_windows), "--weights", str(umaze_windows)],
    }
    for expected, args in cases.items():
        code, _, stderr = _diagnose(capsys, "--checkpoint", str(tiny_run), *args, "--out", str(tmp_path / "d"))
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], stderr
    assert not (tmp_path / "d").exists()
