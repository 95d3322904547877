"""The navigation imle and imle-mppi planners' int8 generator (`--dtype int8`, imlectl/planners/nav_int8.py): plans
near float32, the quantization record `eval --task ucy` and `bench --task navigation` write, one-line refusals.
Needs the deploy extra: run in .venv-deploy (docs/deploy.md). The generator has random weights and the windows are
straight walks (tests/nav_helpers.py): quantization error does not depend on training."""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest
import torch
from nav_helpers import random_nav_run, synthetic_windows

from imlectl.planners.nav_base import NavPlanContext
from tests.conftest import refused

_DEPLOY_EXTRA = find_spec("onnx") is not None and find_spec("onnxruntime") is not None
pytestmark = [
    pytest.mark.deploy,
    pytest.mark.skipif(not _DEPLOY_EXTRA, reason="needs the deploy extra: run in .venv-deploy (docs/deploy.md)"),
]

B, K, H = 2, 8, 20
# ||int8 - fp32|| / ||fp32|| of the imle planner's candidate rows; a quantization with wrong ranges or scales is off
# by about 1 (tests/deploy/test_int8_locomotion.py)
INT8_REL_TOLERANCE = 0.25


@pytest.fixture(scope="module")
def nav(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("nav-int8")
    return {"run": random_nav_run(root / "run"), "windows": synthetic_windows(root / "windows")}


def _context() -> NavPlanContext:
    """Two robots walking towards goals ahead, a pedestrian in the way of the first."""
    return NavPlanContext(
        observation=np.array([[0.0, 0.0, 1.0, 0.0], [0.5, 0.2, 0.3, 0.1]], np.float32),
        goal=np.array([[8.0, 0.0], [3.0, 3.0]], np.float32),
        neighbours=np.array([[[4.0, 0.0, -1.0, 0.0]], [[2.0, 0.5, -1.0, 0.0]]], np.float32),
        neighbour_mask=np.array([[True], [True]]),
        ego_history=np.tile(np.array([0.0, 0.0, 1.0, 0.0], np.float32), (B, 3, 1)),
        radius_m=0.5,
        horizon=H,
        dt_s=0.4,
    )


def _relative(x: np.ndarray, reference: np.ndarray) -> float:
    return float(np.linalg.norm(x - reference) / np.linalg.norm(reference))


@pytest.mark.parametrize("name", ["imle", "imle-mppi"])
def test_the_int8_planners_plan_near_float32(nav: dict[str, Path], name: str) -> None:
    from imlectl.models.runtime import Runtime
    from imlectl.planners.registry import build_planner

    int8 = build_planner(name, nav["run"], K, Runtime("int8"), calibration=nav["windows"], calibration_seed=3)
    fp32 = build_planner(name, nav["run"], K, Runtime())
    plan = int8.plan(_context(), generator=torch.Generator().manual_seed(2))
    reference = fp32.plan(_context(), generator=torch.Generator().manual_seed(2))  # the same latents and noise
    assert plan.trajectory.shape == (B, H, 4) and plan.candidates.shape == (B, K, H, 4)
    assert plan.costs.shape == (B, K) and np.isfinite(plan.costs).all()
    assert 0 < _relative(plan.candidates, reference.candidates) < INT8_REL_TOLERANCE
    record = int8.quantization
    assert record is not None and fp32.quantization is None
    assert (record["dtype"], record["format"]) == ("int8", "QDQ")
    calibration = record["calibration"]
    assert (calibration["windows"], calibration["seed"]) == (64, 3)  # every train window of 64
    assert calibration["source"]["path"] == str(nav["windows"])


def test_eval_ucy_in_int8_records_the_runtime_and_the_quantization(nav: dict[str, Path], tmp_path: Path) -> None:
    from imlectl.artifacts import read_manifest
    from imlectl.cli import main

    args = ["eval", "--task", "ucy", "--planner", "imle-mppi", "--checkpoint", str(nav["run"])]
    args += ["--data", str(nav["windows"]), "--scenes", "2", "--candidates", "4", "--out", str(tmp_path / "ev")]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--dtype", "int8", "--calibration", str(nav["windows"])])
    assert exit_info.value.code in (0, None)
    manifest = read_manifest(tmp_path / "ev", "navigation-evaluation")
    config = manifest.config
    assert (config["dtype"], config["graph"], config["layout"]) == ("int8", "eager", "channels-first")
    assert config["calibration"] == str(nav["windows"])
    assert config["quantization"]["calibration"]["source"]["path"] == str(nav["windows"])
    assert str(nav["windows"]) in [entry["path"] for entry in manifest.inputs]


def test_bench_navigation_times_fp32_and_int8_and_records_the_quantization(
    nav: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both int8 planners at two K share one int8 generator: the run quantizes once, record included."""
    from imlectl.artifacts import read_manifest, read_table
    from imlectl.cli import main
    from imlectl.evaluation import bench

    quantized = []
    calibrated_network = bench.calibrated_network
    monkeypatch.setattr(bench, "calibrated_network", lambda *a: quantized.append(a) or calibrated_network(*a))
    bench.nav_int8_network.cache_clear()
    args = ["bench", "--task", "navigation", "--planners", "imle,imle-mppi", "--dtype", "fp32,int8", "--batch", "4,8"]
    args += ["--graph", "eager", "--layout", "channels-first", "--checkpoint", str(nav["run"])]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--data", str(nav["windows"]), "--repeats", "2", "--warmup", "1", "--out", str(tmp_path / "b")])
    assert exit_info.value.code in (0, None)
    assert len(quantized) == 1
    summary = read_table(tmp_path / "b" / "summary.parquet").to_pydict()
    assert sorted(summary["dtype"]) == ["fp32"] * 4 + ["int8"] * 4
    for row, dtype in enumerate(summary["dtype"]):
        if dtype == "int8":
            assert summary["ratio_to_fp32"][row] > 0
            assert 0 < summary["rel_error_vs_fp32"][row] < INT8_REL_TOLERANCE
    record = read_manifest(tmp_path / "b", "benchmark").config["quantization"]
    assert record["calibration"]["conditions"] == "nav_condition of train windows"


def test_bad_navigation_int8_options_are_one_error_line(
    capsys: pytest.CaptureFixture, nav: dict[str, Path], tmp_path: Path
) -> None:
    ev = ["eval", "--task", "ucy", "--checkpoint", str(nav["run"]), "--data", str(nav["windows"])]
    ev += ["--scenes", "1", "--out", str(tmp_path / "ev")]
    windows = ["--calibration", str(nav["windows"])]
    imle = [*ev, "--planner", "imle"]
    refused(capsys, "--dtype int8 needs --calibration, the navigation run's training windows", *imle, "--dtype", "int8")
    refused(capsys, "--calibration calibrates --dtype int8; the network runs fp32", *imle, "--dtype", "fp32", *windows)
    refused(capsys, "planner 'cobl' has no int8 networks here", *ev, "--planner", "cobl", "--dtype", "int8", *windows)
    refused(capsys, "planner 'mppi' has no int8 networks here", *ev, "--planner", "mppi", "--dtype", "int8", *windows)
    serve = ["serve", "--planner", "imle", "--checkpoint", str(nav["run"]), "--dtype", "int8"]
    refused(capsys, "serve runs no int8 networks", *serve)
    assert not any(tmp_path.iterdir())


def test_navigation_int8_without_onnxruntime_is_one_error_line(
    capsys: pytest.CaptureFixture, nav: dict[str, Path], tmp_path: Path, without_onnxruntime: None
) -> None:
    ev = ["eval", "--task", "ucy", "--planner", "imle", "--checkpoint", str(nav["run"]), "--data", str(nav["windows"])]
    ev += ["--dtype", "int8", "--calibration", str(nav["windows"]), "--out", str(tmp_path / "ev")]
    refused(capsys, "--dtype int8 runs on ONNX Runtime: onnx or onnxruntime is not installed; install the deploy", *ev)
    assert not (tmp_path / "ev").exists()
