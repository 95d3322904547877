"""The locomotion imle planner's int8 networks (`--dtype int8`, imlectl/planners/int8.py): plans near float32 with
its best candidate chosen, the quantization record, `bench --task loco` and `eval --task hopper` in int8, one-line
refusals. Needs the deploy extra: run in .venv-deploy (docs/deploy.md), like tests/deploy/test_quantize.py."""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest
import torch

from imlectl.planners.base import PlanContext
from tests.conftest import TINY, refused

_DEPLOY_EXTRA = find_spec("onnx") is not None and find_spec("onnxruntime") is not None
pytestmark = [
    pytest.mark.deploy,
    pytest.mark.skipif(not _DEPLOY_EXTRA, reason="needs the deploy extra: run in .venv-deploy (docs/deploy.md)"),
]

OBS, ACT, H, K = 5, 2, 16, 8
SMALL = ["model.base_dim=8", "model.cond_dim=16", "model.groups=4", "model.dim_mults=[1, 2]", f"task.horizon={H}"]
SMALL += ["value.base_dim=8", "value.dim_mults=[1, 2]"]
# ||int8 - fp32|| / ||fp32|| of the random-weight networks' candidates and values: measured 0.05 and 0.07 (tiny),
# 0.065 (hopper); a quantization with wrong ranges or scales is off by about 1
INT8_REL_TOLERANCE = 0.25


def _tiny_networks():
    from imlectl.config import resolve_preset
    from imlectl.datasets.normalization import LimitsNormalizer
    from imlectl.models.checkpoint import CheckpointInfo
    from imlectl.models.registry import build_model
    from imlectl.models.value import ValueFunction

    config = resolve_preset("loco-hopper", SMALL)
    dim = OBS + ACT
    low, high = np.full(dim, -2.0, np.float32), np.full(dim, 2.0, np.float32)
    info = CheckpointInfo(config, "imle", "test", OBS, dim, OBS, LimitsNormalizer(low, high), 0, 0, "")
    torch.manual_seed(0)
    return build_model(info).eval(), ValueFunction(config.value, config.model, H, dim).eval(), info


def _calibration(latent_dim: int, rows: int = 256):
    from imlectl.planners.int8 import Calibration

    rng = np.random.default_rng(0)
    latents = rng.standard_normal((rows, latent_dim, H), dtype=np.float32)
    inputs = {"z": latents, "cond": rng.uniform(-1, 1, (rows, OBS)).astype(np.float32)}
    return Calibration(inputs, {"method": "MinMax", "rows": rows, "seed": 0, "source": "uniform conditions"})


def _relative(x: np.ndarray, reference: np.ndarray) -> float:
    return float(np.linalg.norm(x - reference) / np.linalg.norm(reference))


def test_the_int8_planner_plans_near_float32_and_executes_its_best_candidate() -> None:
    from imlectl.models.runtime import Runtime
    from imlectl.planners.locomotion import locomotion_planner

    model, value, info = _tiny_networks()
    int8 = locomotion_planner("imle", model, value, info, K, Runtime("int8"), _calibration(model.latent_dim))
    fp32 = locomotion_planner("imle", model, value, info, K, Runtime())
    ctx = PlanContext(np.random.default_rng(1).uniform(-1, 1, (3, OBS)).astype(np.float32))
    plan = int8.plan(ctx, generator=torch.Generator().manual_seed(2))
    reference = fp32.plan(ctx, generator=torch.Generator().manual_seed(2))  # the same latents
    assert plan.candidates.shape == (3, K, H, OBS + ACT) and plan.costs.shape == (3, K)
    assert plan.trajectory.shape == (3, H, OBS + ACT)
    for b in range(3):
        np.testing.assert_array_equal(plan.trajectory[b], plan.candidates[b, plan.costs[b].argmin()])
    assert 0 < _relative(plan.candidates, reference.candidates) < INT8_REL_TOLERANCE
    normalised = torch.from_numpy(info.normalizer.normalize(plan.candidates.reshape(-1, H, OBS + ACT)))
    with torch.no_grad():  # the float32 value of the int8 planner's own candidates
        values = value(normalised, 0.0).view(3, K).numpy()
    assert 0 < _relative(-plan.costs, values) < INT8_REL_TOLERANCE
    record = int8.quantization
    assert record is not None and fp32.quantization is None
    for network in ("generator", "value"):
        assert (record[network]["dtype"], record[network]["format"]) == ("int8", "QDQ")
        assert record[network]["calibration"]["rows"] == 256
    assert "generator's outputs" in record["value"]["calibration"]["inputs"]


def test_bench_loco_times_imle_in_fp32_and_int8_and_records_both_networks(tmp_path: Path) -> None:
    from imlectl.artifacts import read_manifest, read_table
    from imlectl.cli import main

    args = ["bench", "--task", "loco", "--planners", "imle", "--dtype", "fp32,int8", "--batch", "4"]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--repeats", "2", "--warmup", "1", "--out", str(tmp_path / "b")])
    assert exit_info.value.code in (0, None)
    summary = read_table(tmp_path / "b" / "summary.parquet").to_pydict()
    cases = list(zip(summary["dtype"], summary["graph"], summary["layout"], strict=True))
    assert sorted(cases) == [("fp32", "eager", "channels-first"), ("int8", "eager", "channels-first")]
    int8 = summary["dtype"].index("int8")
    assert summary["ratio_to_fp32"][int8] > 0
    assert 0 < summary["rel_error_vs_fp32"][int8] < INT8_REL_TOLERANCE
    record = read_manifest(tmp_path / "b", "benchmark").config["quantization"]
    assert record["generator"]["calibration"]["rows"] == 256
    assert record["generator"]["calibration"]["source"].startswith("Hopper-v5 states")
    assert record["value"]["dtype"] == "int8"


@pytest.fixture(scope="module")
def hopper(project_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """2,000 steps of the expert hopper, its windows, and tiny imle and value runs on them."""
    from imlectl.config import resolve_preset
    from imlectl.datasets.loco import write_loco_dataset
    from imlectl.datasets.windows import prepare_d4rl_windows
    from imlectl.training.run import train_model

    root = tmp_path_factory.mktemp("hopper")
    raw = write_loco_dataset(root / "raw", "hopper", "expert", project_data / "policies", 2000, seed=0)
    runs = {"windows": prepare_d4rl_windows(raw, root / "windows", horizon=32, stride=4)}
    value = ["value.base_dim=8", "value.dim_mults=[1, 2]", "diffusion.num_train_steps=5"]
    for name, preset, extra in (("imle", "loco-hopper", []), ("value", "diffuser-loco-hopper", value)):
        runs[name] = root / name
        train_model(runs["windows"], runs[name], resolve_preset(preset, [*TINY, *extra]), seed=0, family=name)
    return runs


def _eval_args(hopper: dict[str, Path], out: Path) -> list[str]:
    runs = ["--checkpoint", str(hopper["imle"]), "--value", str(hopper["value"])]
    return ["eval", "--task", "hopper", "--planner", "imle", *runs, "--episodes", "1", "--out", str(out)]


def test_eval_in_int8_records_the_runtime_the_calibration_and_both_networks(
    hopper: dict[str, Path], tmp_path: Path
) -> None:
    from imlectl.cli import main
    from imlectl.evaluation.results import read_evaluation

    args = [*_eval_args(hopper, tmp_path / "ev"), "--max-steps", "5", "--candidates", "4", "--dtype", "int8"]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--calibration", str(hopper["windows"])])
    assert exit_info.value.code in (0, None)
    evaluation = read_evaluation(tmp_path / "ev")
    config = evaluation.config
    assert (config["dtype"], config["graph"], config["layout"]) == ("int8", "eager", "channels-first")
    assert config["calibration"] == str(hopper["windows"])
    calibration = config["quantization"]["generator"]["calibration"]
    assert (calibration["windows"], calibration["seed"]) == (256, 0)
    assert calibration["source"]["path"] == str(hopper["windows"])
    assert config["quantization"]["value"]["format"] == "QDQ"
    assert evaluation.rollouts["candidates"].shape[1:] == (4, 32, 14)


def test_bad_int8_options_are_one_error_line(
    capsys: pytest.CaptureFixture, hopper: dict[str, Path], tiny_run: Path, tmp_path: Path
) -> None:
    ev = _eval_args(hopper, tmp_path / "ev")
    windows = ["--calibration", str(hopper["windows"])]
    diffuser = [arg if arg != "imle" else "diffuser" for arg in ev]
    refused(
        capsys,
        "locomotion planner 'diffuser' has no int8 networks; --dtype int8 is for imle",
        *diffuser,
        "--dtype",
        "int8",
    )
    refused(capsys, "--dtype int8 needs --calibration, the generator's training windows", *ev, "--dtype", "int8")
    refused(capsys, "--calibration calibrates --dtype int8; the networks run fp32", *ev, *windows)
    refused(
        capsys,
        "use --layout channels-first, not time-major",
        *ev,
        *windows,
        "--dtype",
        "int8",
        "--layout",
        "time-major",
    )
    refused(capsys, "--graph compiled is torch's", *ev, *windows, "--dtype", "int8", "--graph", "compiled")
    maze = ["eval", "--task", "maze2d-umaze", "--planner", "imle", "--checkpoint", str(tiny_run), "--dtype", "int8"]
    refused(capsys, "planner 'imle' has no int8 networks here", *maze, "--out", str(tmp_path / "m"))
    bench = ["bench", "--task", "loco", "--planners", "diffuser", "--dtype", "int8", "--out", str(tmp_path / "b")]
    refused(capsys, "--dtype int8 runs the int8 networks of --planners imle on --task loco; not of diffuser", *bench)
    assert not any(tmp_path.iterdir())


def test_int8_without_onnxruntime_is_one_error_line(
    capsys: pytest.CaptureFixture, hopper: dict[str, Path], tmp_path: Path, without_onnxruntime: None
) -> None:
    ev = [*_eval_args(hopper, tmp_path / "ev"), "--dtype", "int8", "--calibration", str(hopper["windows"])]
    refused(capsys, "--dtype int8 runs on ONNX Runtime: onnx or onnxruntime is not installed; install the deploy", *ev)
    assert not (tmp_path / "ev").exists()
