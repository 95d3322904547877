"""A damaged or mismatched checkpoint is one red line naming the file, exit 2, whichever command reads it.

Each checkpoint here has a manifest re-hashed over its damaged files, so the loaders themselves are tested
(an unmatched hash is refused earlier: tests/artifacts/test_verification.py).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

from conftest import TINY, refused, tiny_config
from safetensors.torch import save_file

from imlectl.artifacts import file_sha256
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.models.registry import build_model


def _rehash(run: Path) -> None:
    """Rewrite the manifest's sha256s to match the files as they are now."""
    manifest = run / "manifest.json"
    record = json.loads(manifest.read_text())
    record["files"] = {name: file_sha256(run / name) for name in record["files"]}
    manifest.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")


def _damaged(tiny_run: Path, tmp_path: Path, name: str, size: int) -> Path:
    run = shutil.copytree(tiny_run, tmp_path / "run")
    with open(run / name, "r+b") as handle:
        handle.truncate(size)
    _rehash(run)
    return run


def _eval(run: Path, tmp_path: Path) -> list[str]:
    return ["eval", "--planner", "imle", "--task", "maze2d-umaze", "--checkpoint", str(run), "--episodes", "1",
            "--out", str(tmp_path / "ev")]  # fmt: skip


def _resume(run: Path, windows: Path) -> list[str]:
    sets = [arg for item in [*TINY, "train.steps=30"] for arg in ("--set", item)]
    return ["train", "--preset", "maze2d-umaze", "--data", str(windows), "--out", str(run), "--resume", *sets]


def test_truncated_ema_weights_in_eval(capsys, tiny_run: Path, tmp_path: Path) -> None:
    run = _damaged(tiny_run, tmp_path, "ema.safetensors", 1000)
    refused(capsys, "ema.safetensors: not a readable safetensors file", *_eval(run, tmp_path))
    assert not (tmp_path / "ev").exists()


def test_corrupt_header_in_bench(capsys, tiny_run: Path, tmp_path: Path) -> None:
    run = _damaged(tiny_run, tmp_path, "ema.safetensors", 4)
    refused(capsys, "ema.safetensors: not a readable safetensors file",
             "bench", "--checkpoint", str(run), "--batch", "1", "--out", str(tmp_path / "b"))  # fmt: skip


def test_truncated_model_weights_in_resume(capsys, tiny_run: Path, umaze_windows: Path, tmp_path: Path) -> None:
    run = _damaged(tiny_run, tmp_path, "model.safetensors", 1000)
    refused(capsys, "model.safetensors: not a readable safetensors file", *_resume(run, umaze_windows))


def test_a_bad_state_json_in_resume(capsys, tiny_run: Path, umaze_windows: Path, tmp_path: Path) -> None:
    run = shutil.copytree(tiny_run, tmp_path / "run")
    (run / "state.json").write_text('{"param_groups": []}\n')
    _rehash(run)
    refused(capsys, "state.json: not a valid training state (KeyError: 'step')", *_resume(run, umaze_windows))


def test_weights_of_another_architecture(capsys, tiny_run: Path, tmp_path: Path) -> None:
    run = shutil.copytree(tiny_run, tmp_path / "run")
    other = build_model(replace(read_checkpoint_info(run), run=tiny_config("model.base_dim=16")))
    save_file(other.state_dict(), run / "ema.safetensors")
    _rehash(run)
    refused(capsys, "ema.safetensors: weights of another architecture than the model its manifest describes",
             *_eval(run, tmp_path))  # fmt: skip
