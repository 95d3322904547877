"""bfloat16 only where this CPU has kernels for it: `train.precision=auto` and the slow-bf16 warning."""

from pathlib import Path

import pytest
import torch
from conftest import TINY

from imlectl import cpu_features
from imlectl.artifacts import read_manifest
from imlectl.cli import main
from imlectl.config import resolve_preset
from imlectl.errors import ConfigError


@pytest.mark.parametrize(("native", "expected"), [(True, "bf16"), (False, "fp32")])
def test_auto_precision_resolves_by_the_cpu(monkeypatch: pytest.MonkeyPatch, native: bool, expected: str) -> None:
    monkeypatch.setattr(cpu_features, "has_bf16_kernels", lambda: native)
    assert resolve_preset("maze2d-umaze", ["train.precision=auto"]).train.precision == expected
    assert resolve_preset("maze2d-umaze", ["train.precision=fp32"]).train.precision == "fp32"


def test_this_cpu_resolves_auto_to_its_own_fast_precision() -> None:
    expected = "bf16" if cpu_features.has_bf16_kernels() else "fp32"
    assert resolve_preset("maze2d-umaze", ["train.precision=auto"]).train.precision == expected


@pytest.mark.parametrize(
    ("avx512_bf16", "amx", "onednn", "expected"),
    [(False, False, True, False), (True, False, True, True), (False, True, True, True), (True, True, False, False)],
)
def test_bf16_kernels_need_the_cpus_own_bfloat16_instructions(
    monkeypatch: pytest.MonkeyPatch, avx512_bf16: bool, amx: bool, onednn: bool, expected: bool
) -> None:
    """oneDNN accepts bf16 on any AVX-512 CPU (the first case: an AVX-512 VNNI Xeon), where it is 4x slower."""
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx)
    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: onednn)
    assert cpu_features.has_bf16_kernels() is expected


def test_unknown_precision_names_the_choices() -> None:
    with pytest.raises(ConfigError, match="'fp32', 'bf16' or 'auto', got 'fp16'"):
        resolve_preset("maze2d-umaze", ["train.precision=fp16"])


def test_warning_only_for_bfloat16_on_a_cpu_without_its_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cpu_features, "has_bf16_kernels", lambda: False)
    assert cpu_features.slow_bf16_warning("fp32") is None
    for precision in ("bf16", "mixed"):
        assert "no bfloat16 kernels" in cpu_features.slow_bf16_warning(precision)
    monkeypatch.setattr(cpu_features, "has_bf16_kernels", lambda: True)
    assert cpu_features.slow_bf16_warning("bf16") is None


def _train(capsys: pytest.CaptureFixture, data: Path, out: Path, precision: str) -> str:
    overrides = [arg for item in [*TINY, "train.steps=5", f"train.precision={precision}"] for arg in ("--set", item)]
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--preset", "maze2d-umaze", "--data", str(data), "--out", str(out), *overrides])
    assert exit_info.value.code in (0, None)
    return capsys.readouterr().err


def test_train_warns_once_and_still_trains(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, umaze_windows: Path, tmp_path: Path
) -> None:
    monkeypatch.setattr(cpu_features, "has_bf16_kernels", lambda: False)
    err = _train(capsys, umaze_windows, tmp_path / "bf16", "bf16")
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "no bfloat16 kernels" in warnings[0], err
    assert read_manifest(tmp_path / "bf16", "checkpoint").config["step"] == 5
    assert "warning:" not in _train(capsys, umaze_windows, tmp_path / "fp32", "fp32")


def _eval(capsys: pytest.CaptureFixture, checkpoint: Path, out: Path) -> tuple[int, str]:
    args = ["eval", "--planner", "imle", "--task", "maze2d-umaze", "--checkpoint", str(checkpoint)]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--episodes", "1", "--dtype", "bf16", "--out", str(out)])
    return exit_info.value.code, capsys.readouterr().err


def test_eval_warns_when_it_plans_and_bad_input_still_gets_one_line(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, tiny_run: Path, tmp_path: Path
) -> None:
    monkeypatch.setattr(cpu_features, "has_bf16_kernels", lambda: False)
    code, err = _eval(capsys, tiny_run, tmp_path / "eval")
    assert code in (0, None) and sum(line.startswith("warning:") for line in err.splitlines()) == 1, err
    code, err = _eval(capsys, tmp_path / "no-such-run", tmp_path / "eval2")
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
