"""The determinism promise (docs/artifacts.md): each stage run twice with the same seed and inputs writes the same
bytes in the files the promise covers; the files that hold timings are named there and left out here."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import TINY

from imlectl.cli import main

# The files each stage writes that hold wall-clock timings, so differ between runs (docs/artifacts.md).
TIMED = {
    "train": {"train_log.parquet", "manifest.json"},
    "eval": {"latency.parquet", "summary.parquet", "manifest.json"},
}


def _run(*args: str) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    assert exit_info.value.code in (0, None)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _stage_twice(out: Path, *args: str) -> None:
    """Run a stage into `out` twice (removed in between); the covered files must not change."""
    _run(*args, "--out", str(out))
    first = _files(out)
    shutil.rmtree(out)
    _run(*args, "--out", str(out))
    second = _files(out)
    assert first.keys() == second.keys()
    timed = TIMED.get(args[0], set())
    assert timed <= first.keys()
    for file in first.keys() - timed:
        assert first[file] == second[file], f"{out.name}/{file} differs between two runs"


def test_every_stage_twice_gives_the_same_covered_bytes(tmp_path: Path) -> None:
    raw, windows, weights, run, ev = (str(tmp_path / name) for name in ("raw", "windows", "weights", "run", "ev"))
    sets = [arg for item in TINY for arg in ("--set", item)]
    _stage_twice(Path(raw), "data", "generate", "maze2d", "--steps", "3000")
    _stage_twice(Path(windows), "data", "prepare", "d4rl", "--in", raw, "--horizon", "32", "--stride", "4")
    _stage_twice(Path(weights), "weights", "--in", windows)
    _stage_twice(Path(run), "train", "--preset", "maze2d-umaze", "--data", windows, *sets)
    _stage_twice(
        Path(ev), "eval", "--planner", "imle", "--task", "maze2d-umaze", "--checkpoint", run, "--episodes", "1"
    )
