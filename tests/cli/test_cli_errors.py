"""Bad input gives one line on stderr, exit code 2, no traceback, and leaves existing artifacts alone."""

from pathlib import Path

import h5py
import numpy as np
import pytest

from imlectl.artifacts import file_sha256
from imlectl.cli import main


def _run(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    err = capsys.readouterr().err
    return exit_info.value.code, err


def _one_error_line(code: int, err: str, expected: str) -> None:
    assert code == 2
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and expected in lines[0], lines[0]


def _d4rl_file(path: Path, observations: np.ndarray | None) -> Path:
    with h5py.File(path, "w") as handle:
        n = 10
        if observations is not None:
            handle["observations"] = observations
        handle["actions"] = np.zeros((n, 2), np.float32)
        handle["rewards"] = np.zeros(n, np.float32)
        handle["terminals"] = np.zeros(n, bool)
        handle["timeouts"] = np.zeros(n, bool)
    return path


def test_missing_path(capsys, tmp_path: Path) -> None:
    code, err = _run(capsys, "data", "prepare", "d4rl", "--in", str(tmp_path / "nope"), "--horizon", "8",
                     "--out", str(tmp_path / "w"))  # fmt: skip
    _one_error_line(code, err, "nope: no such artifact folder")


def test_wrong_artifact_kind(capsys, umaze_raw: Path, tmp_path: Path) -> None:
    code, err = _run(
        capsys, "train", "--preset", "maze2d-umaze", "--data", str(umaze_raw), "--out", str(tmp_path / "r")
    )
    _one_error_line(code, err, "expected an artifact of kind windows, found kind 'trajectories'")


def test_hdf5_without_observations(capsys, tmp_path: Path) -> None:
    file = _d4rl_file(tmp_path / "bad.hdf5", None)
    code, err = _run(capsys, "data", "import", "d4rl", str(file), "--out", str(tmp_path / "raw"))
    _one_error_line(code, err, "bad.hdf5: missing D4RL key(s) observations")
    assert not (tmp_path / "raw").exists()


def test_nan_in_observations(capsys, tmp_path: Path) -> None:
    observations = np.zeros((10, 4), np.float32)
    observations[3, 1] = np.nan
    file = _d4rl_file(tmp_path / "nan.hdf5", observations)
    code, err = _run(capsys, "data", "import", "d4rl", str(file), "--out", str(tmp_path / "raw"))
    _one_error_line(code, err, "'observations' has 1 NaN/inf value(s), first at row 3")


def test_checkpoint_that_does_not_match_the_task(capsys, tiny_run: Path, tmp_path: Path) -> None:
    code, err = _run(capsys, "eval", "--planner", "imle", "--task", "maze2d-medium", "--checkpoint", str(tiny_run),
                     "--episodes", "1", "--out", str(tmp_path / "ev"))  # fmt: skip
    _one_error_line(code, err, "trained on maze2d-umaze-v1")


def test_zero_steps(capsys, umaze_windows: Path, tmp_path: Path) -> None:
    code, err = _run(capsys, "train", "--preset", "maze2d-umaze", "--data", str(umaze_windows),
                     "--out", str(tmp_path / "r"), "--steps", "0")  # fmt: skip
    _one_error_line(code, err, "train.steps must be > 0, got 0")
    assert not (tmp_path / "r").exists()


def test_failed_stage_keeps_the_previous_artifact(capsys, umaze_raw: Path, umaze_windows: Path) -> None:
    before = file_sha256(umaze_windows)
    code, err = _run(capsys, "data", "prepare", "d4rl", "--in", str(umaze_raw), "--horizon", "999999",
                     "--out", str(umaze_windows))  # fmt: skip
    _one_error_line(code, err, "--horizon 999999 is longer than every segment")
    assert file_sha256(umaze_windows) == before


def test_unknown_planner_and_task(capsys, tiny_run: Path, tmp_path: Path) -> None:
    args = ["--checkpoint", str(tiny_run), "--out", str(tmp_path / "ev")]
    _one_error_line(*_run(capsys, "eval", "--planner", "nope", "--task", "maze2d-umaze", *args), "known planners: imle")
    _one_error_line(*_run(capsys, "eval", "--planner", "imle", "--task", "x", *args), "known tasks: maze2d-umaze")
    _one_error_line(  # a navigation planner on Maze2D: the Maze2D planners listed
        *_run(capsys, "eval", "--planner", "mppi", "--task", "maze2d-umaze", *args),
        "--planner mppi does not plan --task maze2d-umaze; its planners: imle, diffuser, cfm (alias cfm-nav), "
        "imle-onnx",
    )
    ucy = ["--task", "ucy", "--data", str(tmp_path), "--out", str(tmp_path / "ev")]  # refused before reading data
    _one_error_line(*_run(capsys, "eval", "--planner", "diffuser", *ucy), "--planner diffuser does not plan --task ucy")


def test_unknown_layout_and_graph(capsys, tiny_run: Path, tmp_path: Path) -> None:
    args = ["--planner", "imle", "--task", "maze2d-umaze", "--checkpoint", str(tiny_run), "--out", str(tmp_path / "e")]
    _one_error_line(*_run(capsys, "eval", *args, "--layout", "nhwc"), "unknown layout 'nhwc'")
    _one_error_line(*_run(capsys, "eval", *args, "--graph", "jit"), "unknown --graph 'jit'")
    retired = "--graph frozen (the TorchScript graph; torch 2.13 deprecates torch.jit) is retired; use compiled"
    _one_error_line(*_run(capsys, "eval", *args, "--graph", "frozen"), retired)
    assert not (tmp_path / "e").exists()


def test_unknown_or_unusable_device(capsys, monkeypatch, tiny_run: Path, tmp_path: Path) -> None:
    args = ["--task", "maze2d-umaze", "--checkpoint", str(tiny_run), "--out", str(tmp_path / "e"), "--episodes", "1"]
    _one_error_line(*_run(capsys, "eval", "--planner", "imle", *args, "--device", "gpu"), "unknown --device 'gpu'")
    monkeypatch.setattr("torch.cuda.is_available", lambda: False)
    _one_error_line(*_run(capsys, "eval", "--planner", "imle", *args, "--device", "cuda"), "sees no CUDA device")
    monkeypatch.setattr("torch.cuda.is_available", lambda: True)  # past the check: the planner is the problem
    _one_error_line(*_run(capsys, "eval", "--planner", "diffuser", *args, "--device", "cuda"), "runs on the CPU only")
    bench = ["bench", "--train", "--device", "cuda", "--out", str(tmp_path / "b")]
    _one_error_line(*_run(capsys, *bench), "bench --train times training on the CPU")
    bench = ["bench", "--train", "--layout", "channels-last", "--out", str(tmp_path / "b")]
    _one_error_line(
        *_run(capsys, *bench), "--layout is a planning option; bench --train does not take it (the training"
    )
    bench = ["bench", "--planners", "imle", "--set", "train.steps=3", "--out", str(tmp_path / "b")]
    _one_error_line(*_run(capsys, *bench), "--set is a training option; bench does not take it")
    assert not (tmp_path / "e").exists() and not (tmp_path / "b").exists()


def test_ctrl_c_is_one_line_and_exit_code_130(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import imlectl.datasets.maze2d as maze2d

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(maze2d, "write_maze2d_dataset", interrupted)
    code, err = _run(capsys, "data", "generate", "maze2d", "--maze", "umaze", "--out", str(tmp_path / "raw"))
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 130 and len(lines) == 1 and lines[0].startswith("error: interrupted"), err
    assert not (tmp_path / "raw").exists()
