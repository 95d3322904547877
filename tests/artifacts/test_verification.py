"""Reads verify each file against the manifest's sha256, from a cache keyed by the file's identity."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from imlectl.artifacts import Manifest, atomic_directory, hash_cache, read_manifest, write_arrays, write_manifest
from imlectl.cli import main
from imlectl.errors import ArtifactError


def _flip_byte(file: Path, offset: int) -> None:
    data = bytearray(file.read_bytes())
    data[offset] ^= 0x01
    file.write_bytes(bytes(data))


def test_a_flipped_byte_in_the_ema_weights_is_one_red_line(capsys, tiny_run: Path, tmp_path: Path) -> None:
    run = shutil.copytree(tiny_run, tmp_path / "run")
    read_manifest(run, "checkpoint")  # verified once: its hashes are cached
    ema = run / "ema.safetensors"
    _flip_byte(ema, ema.stat().st_size - 3)  # a weight's byte, the size unchanged
    with pytest.raises(SystemExit) as exit_info:
        main(["eval", "--planner", "imle", "--task", "maze2d-umaze", "--checkpoint", str(run), "--episodes", "1",
              "--out", str(tmp_path / "ev")])  # fmt: skip
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exit_info.value.code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "ema.safetensors: corrupt, its sha256 differs from the one in manifest.json" in lines[0]
    assert not (tmp_path / "ev").exists()


def test_unchanged_files_are_not_hashed_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "a"
    with atomic_directory(out, "test") as tmp:
        write_arrays(tmp / "x.hdf5", {"x": np.arange(1000)})
        write_manifest(tmp, Manifest("test", 1, "test", {}))
    hashed = []
    real = hash_cache.hash_file

    def counting(path: Path) -> str:
        hashed.append(path)
        return real(path)

    monkeypatch.setattr(hash_cache, "hash_file", counting)
    read_manifest(out)
    read_manifest(out)
    assert hashed == []  # the writer's hashes serve the reads
    _flip_byte(out / "x.hdf5", 10)
    with pytest.raises(ArtifactError, match="x.hdf5: corrupt"):
        read_manifest(out)
    assert hashed == [out / "x.hdf5"]  # changed: hashed again
