"""int8 ONNX export (imlectl/export/quantize.py): QDQ nodes, planning within tolerance, reproducible calibration,
one-line errors. Needs the deploy extra: run in .venv-deploy (docs/deploy.md), like tests/deploy/test_onnx.py."""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import refused

_DEPLOY_EXTRA = find_spec("onnx") is not None and find_spec("onnxruntime") is not None
pytestmark = [
    pytest.mark.deploy,
    pytest.mark.skipif(not _DEPLOY_EXTRA, reason="needs the deploy extra: run in .venv-deploy (docs/deploy.md)"),
]

CALIBRATION_WINDOWS = 64
# mean |int8 - fp32| / mean |fp32| of the tiny run's normalised output on uniform conditions: measured 0.045-0.051
# (the Maze2D medium network's on held-out windows: 0.04, docs/deploy.md)
INT8_REL_TOLERANCE = 0.1


def _export(run: Path, windows: Path, out: Path, seed: int = 0) -> Path:
    from imlectl.export import export_onnx
    from imlectl.export.quantize import Quantization

    quantization = Quantization("int8", windows, CALIBRATION_WINDOWS, seed)
    return export_onnx(run, out, num_candidates=4, quantization=quantization)


@pytest.fixture(scope="module")
def exports(tiny_run: Path, umaze_windows: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from imlectl.export import export_onnx

    folder = tmp_path_factory.mktemp("int8")
    return {
        "fp32": export_onnx(tiny_run, folder / "fp32.onnx", num_candidates=4),
        "int8": _export(tiny_run, umaze_windows, folder / "int8.onnx"),
    }


def _contexts(batch: int):
    from imlectl.envs.maze2d import Maze2DEnv
    from imlectl.planners.base import PlanContext

    env = Maze2DEnv("umaze")
    rng = np.random.default_rng(0)
    obs = np.stack([env.reset(rng) for _ in range(batch)]).astype(np.float32)
    goal = np.tile(np.concatenate([env.target, np.zeros(2)]).astype(np.float32), (batch, 1))
    return PlanContext(obs, goal)


def test_the_int8_file_holds_qdq_nodes_int8_weights_and_its_record(exports: dict[str, Path]) -> None:
    import onnx

    from imlectl.planners.onnx_runtime import QUANTIZATION_KEY, create_session, quantization_record, read_onnx_info

    proto = onnx.load(exports["int8"])
    ops = {node.op_type for node in proto.graph.node}
    assert {"QuantizeLinear", "DequantizeLinear", "Conv", "ConvTranspose", "Gemm"} <= ops
    int8_weights = [t for t in proto.graph.initializer if t.data_type == onnx.TensorProto.INT8 and len(t.dims) >= 2]
    assert len(int8_weights) >= 10  # every convolution's and linear's weight
    assert not {node.op_type for node in onnx.load(exports["fp32"]).graph.node} & {"QuantizeLinear"}
    metadata = create_session(exports["int8"]).get_modelmeta().custom_metadata_map
    record = quantization_record(metadata)
    assert record is not None and QUANTIZATION_KEY in metadata
    assert (record["dtype"], record["format"]) == ("int8", "QDQ")
    assert record["calibration"]["windows"] == CALIBRATION_WINDOWS and record["calibration"]["seed"] == 0
    assert quantization_record(create_session(exports["fp32"]).get_modelmeta().custom_metadata_map) is None
    assert read_onnx_info(exports["int8"]).as_dict() == read_onnx_info(exports["fp32"]).as_dict()


def test_its_outputs_are_near_float32_and_the_planner_plans_with_it(exports: dict[str, Path]) -> None:
    from imlectl.planners.onnx_runtime import OnnxIMLEPlanner, create_session, read_onnx_info

    info, rng = read_onnx_info(exports["fp32"]), np.random.default_rng(5)
    latents = rng.standard_normal((16, info.latent_dim, info.horizon), dtype=np.float32)
    feed = {"z": latents, "cond": rng.uniform(-1, 1, (16, info.condition_dim)).astype(np.float32)}
    expected = create_session(exports["fp32"]).run(None, feed)[0]  # normalised trajectories
    got = create_session(exports["int8"]).run(None, feed)[0]
    error = np.abs(got - expected).mean() / np.abs(expected).mean()
    assert 0 < error < INT8_REL_TOLERANCE, error
    planner = OnnxIMLEPlanner(exports["int8"])
    plan = planner.plan(_contexts(3), generator=np.random.default_rng(0))
    assert plan.candidates.shape == (3, 4, 32, 6) and np.isfinite(plan.candidates).all()
    assert plan.trajectory.shape == (3, 32, 6)


def test_the_same_seed_calibrates_to_the_same_bytes(
    tiny_run: Path, umaze_windows: Path, exports: dict[str, Path], tmp_path: Path
) -> None:
    again = _export(tiny_run, umaze_windows, tmp_path / "again.onnx", seed=0)
    other = _export(tiny_run, umaze_windows, tmp_path / "other.onnx", seed=1)
    assert again.read_bytes() == exports["int8"].read_bytes()
    assert other.read_bytes() != again.read_bytes()


def test_export_cli_quantizes(tiny_run: Path, umaze_windows: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from imlectl.cli import app
    from imlectl.planners.onnx_runtime import create_session, quantization_record

    out = tmp_path / "cli.onnx"
    args = ["export", "onnx", "--checkpoint", str(tiny_run), "--out", str(out), "--quantize", "int8"]
    result = CliRunner().invoke(app, [*args, "--calibration", str(umaze_windows), "--calibration-windows", "32"])
    assert result.exit_code == 0, result.output
    record = quantization_record(create_session(out).get_modelmeta().custom_metadata_map)
    assert record is not None and record["calibration"]["windows"] == 32
    assert [p.name for p in tmp_path.iterdir()] == ["cli.onnx"]  # no temporary left behind


@pytest.fixture(scope="module")
def medium_windows(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from imlectl.datasets.maze2d.generate import write_maze2d_dataset
    from imlectl.datasets.windows import prepare_d4rl_windows

    folder = tmp_path_factory.mktemp("medium")
    raw = write_maze2d_dataset(folder / "raw", "medium", 2000, seed=0)
    return prepare_d4rl_windows(raw, folder / "windows", horizon=32, stride=8)


def test_bad_quantization_options_are_one_error_line(
    capsys: pytest.CaptureFixture,
    tiny_run: Path,
    umaze_raw: Path,
    umaze_windows: Path,
    medium_windows: Path,
    tmp_path: Path,
) -> None:
    from imlectl.datasets.windows import prepare_d4rl_windows

    out = tmp_path / "q.onnx"
    export = ["export", "onnx", "--checkpoint", str(tiny_run), "--out", str(out)]
    refused(capsys, "--quantize int8 needs --calibration", *export, "--quantize", "int8")
    refused(capsys, "unknown --quantize 'int4'; known: int8", *export, "--quantize", "int4")
    refused(capsys, "--calibration and --calibration-windows are for --quantize", *export, "--calibration", "w")
    refused(
        capsys,
        "--calibration-windows must be > 0, got 0",
        *export,
        *("--quantize", "int8", "--calibration", str(umaze_windows), "--calibration-windows", "0"),
    )
    refused(
        capsys,
        "--calibration holds maze2d-medium-v1 windows, the checkpoint was trained on maze2d-umaze-v1",
        *export,
        *("--quantize", "int8", "--calibration", str(medium_windows)),
    )
    short = prepare_d4rl_windows(umaze_raw, tmp_path / "h16", horizon=16, stride=16)
    refused(
        capsys,
        "--calibration windows have horizon 16 and conditions of 8, the checkpoint 32 and 8",
        *export,
        *("--quantize", "int8", "--calibration", str(short)),
    )
    assert not out.exists()


def test_bench_times_imle_onnx_in_fp32_and_int8_and_records_the_calibration(
    tiny_run: Path, umaze_windows: Path, tmp_path: Path
) -> None:
    from imlectl.artifacts import read_manifest, read_table
    from imlectl.cli import main
    from imlectl.planners.int8 import DEFAULT_CALIBRATION_WINDOWS

    args = ["bench", "--checkpoint", str(tiny_run), "--data", str(umaze_windows), "--planners", "imle,imle-onnx"]
    with pytest.raises(SystemExit) as exit_info:
        main(
            [
                *args,
                "--dtype",
                "fp32,int8",
                "--batch",
                "1,4",
                "--repeats",
                "2",
                "--warmup",
                "1",
                "--out",
                str(tmp_path / "b"),
            ]
        )
    assert exit_info.value.code in (0, None)
    summary = read_table(tmp_path / "b" / "summary.parquet").to_pydict()
    cases = list(zip(summary["planner"], summary["batch"], summary["dtype"], strict=True))
    assert sorted(cases) == sorted(
        [("imle", k, "fp32") for k in (1, 4)] + [("imle-onnx", k, d) for k in (1, 4) for d in ("fp32", "int8")]
    )  # no int8 case for the torch planner
    int8 = [i for i, case in enumerate(cases) if case[2] == "int8"]
    assert all(summary["ratio_to_fp32"][i] > 0 for i in int8)
    assert all(0 < summary["rel_error_vs_fp32"][i] < INT8_REL_TOLERANCE for i in int8)
    assert all(summary["ratio_to_fp32"][i] == 1.0 for i, case in enumerate(cases) if case[2] == "fp32")
    record = read_manifest(tmp_path / "b", "benchmark").config["quantization"]
    assert (record["dtype"], record["format"]) == ("int8", "QDQ")
    calibration = record["calibration"]
    assert (calibration["windows"], calibration["seed"]) == (DEFAULT_CALIBRATION_WINDOWS, 0)
    assert calibration["source"]["path"] == str(umaze_windows)


def test_eval_of_an_int8_file_records_int8_and_its_quantization(exports: dict[str, Path], tmp_path: Path) -> None:
    from imlectl.cli import main
    from imlectl.evaluation.results import read_evaluation

    args = ["eval", "--planner", "imle-onnx", "--task", "maze2d-umaze", "--checkpoint", str(exports["int8"])]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--episodes", "1", "--out", str(tmp_path / "ev")])
    assert exit_info.value.code in (0, None)
    config = read_evaluation(tmp_path / "ev").config
    assert config["dtype"] == "int8" and config["quantization"]["calibration"]["windows"] == CALIBRATION_WINDOWS


def test_bad_int8_bench_and_eval_options_are_one_error_line(
    capsys: pytest.CaptureFixture, tiny_run: Path, tmp_path: Path
) -> None:
    bench = ["bench", "--checkpoint", str(tiny_run), "--dtype", "fp32,int8", "--out", str(tmp_path / "b")]
    refused(capsys, "--dtype int8 runs the int8 networks of --planners imle-onnx on --task maze2d; not of imle", *bench)
    refused(
        capsys,
        "--dtype int8 quantizes --checkpoint, a trained maze2d or navigation run, calibrated on --data",
        *bench,
        *("--planners", "imle-onnx"),
    )
    ev = ["eval", "--planner", "imle-onnx", "--task", "maze2d-umaze", "--checkpoint", str(tiny_run)]
    refused(
        capsys,
        "planner 'imle-onnx' has no int8 networks here: --dtype int8 is for navigation imle, imle-mppi, the "
        "locomotion imle planner (--task hopper, walker2d, halfcheetah; bench --task loco), or an ONNX file's: "
        "export it with --quantize int8",
        *ev,
        "--dtype",
        "int8",
        "--out",
        str(tmp_path / "ev"),
    )
    assert not (tmp_path / "b").exists() and not (tmp_path / "ev").exists()
