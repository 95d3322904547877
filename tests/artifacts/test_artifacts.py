import json
from pathlib import Path

import numpy as np
import pytest

from imlectl.artifacts import (
    Manifest,
    atomic_directory,
    file_sha256,
    read_arrays,
    read_manifest,
    read_table,
    write_arrays,
    write_manifest,
    write_table,
)
from imlectl.artifacts.atomic import recover
from imlectl.errors import ArtifactError


def _write(path: Path, value: int) -> None:
    with atomic_directory(path, "test") as tmp:
        write_arrays(tmp / "x.hdf5", {"x": np.full(3, value)})
        write_manifest(tmp, Manifest("test", 1, "test", {"value": value}))


def test_atomic_directory_replaces_and_keeps_old_on_failure(tmp_path: Path) -> None:
    out = tmp_path / "a"
    _write(out, 1)
    _write(out, 2)
    assert read_manifest(out, "test").config == {"value": 2}
    with pytest.raises(RuntimeError), atomic_directory(out, "test") as tmp:
        (tmp / "partial").write_text("half")
        raise RuntimeError("killed")
    assert read_manifest(out, "test").config == {"value": 2}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]


def test_backup_left_between_renames_is_restored(tmp_path: Path) -> None:
    out = tmp_path / "a"
    _write(out, 1)
    out.rename(tmp_path / ".a.previous")  # a writer died after moving the old artifact aside
    recover(out)
    assert read_manifest(out).config == {"value": 1}


def test_manifest_records_file_hashes_and_is_deterministic(tmp_path: Path) -> None:
    _write(tmp_path / "a", 5)
    _write(tmp_path / "b", 5)
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["files"]["x.hdf5"] == file_sha256(tmp_path / "a" / "x.hdf5")
    assert file_sha256(tmp_path / "a") == file_sha256(tmp_path / "b")


def test_read_manifest_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match="no such artifact folder"):
        read_manifest(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ArtifactError, match="manifest.json: missing"):
        read_manifest(tmp_path / "empty")
    _write(tmp_path / "a", 1)
    with pytest.raises(ArtifactError, match="expected an artifact of kind windows, found kind 'test'"):
        read_manifest(tmp_path / "a", "windows")
    (tmp_path / "a" / "x.hdf5").unlink()
    with pytest.raises(ArtifactError, match="x.hdf5: listed in the manifest but missing"):
        read_manifest(tmp_path / "a")


def test_hdf5_and_parquet_round_trip(tmp_path: Path) -> None:
    write_arrays(tmp_path / "t.hdf5", {"infos/goal": np.ones((4, 2), np.float32), "a": np.arange(3)})
    arrays = read_arrays(tmp_path / "t.hdf5")
    assert arrays["infos/goal"].shape == (4, 2) and list(arrays["a"]) == [0, 1, 2]
    with pytest.raises(ArtifactError, match="missing dataset 'observations'"):
        read_arrays(tmp_path / "t.hdf5", ["observations"])
    write_table(tmp_path / "t.parquet", {"a": [1, 2], "b": [0.5, 1.5]})
    assert read_table(tmp_path / "t.parquet").num_rows == 2
    with pytest.raises(ArtifactError, match="missing column"):
        read_table(tmp_path / "t.parquet", required=("c",))
