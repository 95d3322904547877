"""More inputs that used to print a traceback: each is one red line naming what was wrong, exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import refused

from imlectl.artifacts import file_sha256


def _d4rl_file(path: Path, **scalars: float) -> Path:
    n = 10
    arrays = {
        "observations": np.zeros((n, 4), np.float32),
        "actions": np.zeros((n, 2), np.float32),
        "rewards": np.zeros(n, np.float32),
        "terminals": np.zeros(n, bool),
        "timeouts": np.zeros(n, bool),
    }
    with h5py.File(path, "w") as handle:
        for key, value in (arrays | {k: np.float32(v) for k, v in scalars.items()}).items():
            handle[key] = value
    return path


@pytest.mark.parametrize(("key", "rank"), [("observations", 2), ("rewards", 1)])
def test_scalar_datasets_in_import(capsys, tmp_path: Path, key: str, rank: int) -> None:
    file = _d4rl_file(tmp_path / "scalar.hdf5", **{key: 1.0})
    refused(capsys, f"scalar.hdf5: '{key}' must be {rank}-D, found shape ()",
             "data", "import", "d4rl", str(file), "--out", str(tmp_path / "raw"))  # fmt: skip
    assert not (tmp_path / "raw").exists()


def test_negative_seed(capsys, tiny_run: Path, tmp_path: Path) -> None:
    raw = str(tmp_path / "raw")
    refused(capsys, "--seed must be >= 0, got -1",
             "data", "generate", "maze2d", "--out", raw, "--steps", "100", "--seed", "-1")  # fmt: skip
    refused(capsys, "--seed must be >= 0, got -2", "eval", "--planner", "imle", "--task", "maze2d-umaze",
             "--checkpoint", str(tiny_run), "--out", str(tmp_path / "ev"), "--seed", "-2")  # fmt: skip
    assert sorted(tmp_path.iterdir()) == []


def test_inspect_a_truncated_hdf5(capsys, umaze_raw: Path, tmp_path: Path) -> None:
    raw = shutil.copytree(umaze_raw, tmp_path / "raw")
    with open(raw / "data.hdf5", "r+b") as handle:
        handle.truncate(2000)
    manifest = json.loads((raw / "manifest.json").read_text())  # a manifest that matches the damaged file
    manifest["files"]["data.hdf5"] = file_sha256(raw / "data.hdf5")
    (raw / "manifest.json").write_text(json.dumps(manifest))
    refused(capsys, "data.hdf5: not a readable HDF5 file", "data", "inspect", str(raw))


@pytest.mark.parametrize("out", [".", "..", "file/raw"])
def test_out_that_cannot_be_an_artifact(capsys, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, out: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("mine\n")
    expected = "file is a file, not a folder" if out == "file/raw" else f"--out {out}: name the artifact to write"
    refused(capsys, expected, "data", "generate", "maze2d", "--out", out, "--steps", "100")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_a_non_finite_number_in_set(capsys, umaze_windows: Path, tmp_path: Path, value: str) -> None:
    refused(capsys, f"train.lr must be a finite number, got {float(value)!r}", "train", "--preset", "maze2d-umaze",
             "--data", str(umaze_windows), "--out", str(tmp_path / "run"), "--set", f"train.lr={value}")  # fmt: skip
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("horizon", "found"), [(None, "missing"), ("32", "'32'"), (32.5, "32.5")])
def test_a_windows_manifest_without_an_integer_horizon(
    capsys, umaze_windows: Path, tmp_path: Path, horizon: object, found: str
) -> None:
    windows = shutil.copytree(umaze_windows, tmp_path / "windows")
    manifest = json.loads((windows / "manifest.json").read_text())
    manifest["config"].pop("horizon")
    if horizon is not None:
        manifest["config"]["horizon"] = horizon
    (windows / "manifest.json").write_text(json.dumps(manifest))
    refused(capsys, f"manifest.json: config 'horizon' must be int, found {found}",
             "train", "--preset", "maze2d-umaze", "--data", str(windows), "--out", str(tmp_path / "run"))  # fmt: skip


def test_nan_in_terminals_and_a_one_row_file_arerefused(capsys, tmp_path: Path) -> None:
    file = _d4rl_file(tmp_path / "flags.hdf5")
    with h5py.File(file, "a") as handle:
        del handle["terminals"]
        handle["terminals"] = np.array([0, 1, np.nan, 0, 0, 0, 0, 0, 0, 0], np.float32)  # NaN used to become True
    refused(capsys, "flags.hdf5: 'terminals' must be boolean or 0/1, found nan at row 2",
             "data", "import", "d4rl", str(file), "--out", str(tmp_path / "raw"))  # fmt: skip
    short = tmp_path / "short.hdf5"
    with h5py.File(short, "w") as handle:
        handle["observations"], handle["actions"] = np.zeros((1, 4), np.float32), np.zeros((1, 2), np.float32)
        handle["rewards"], handle["terminals"], handle["timeouts"] = np.zeros(1), np.zeros(1, bool), np.zeros(1, bool)
    refused(capsys, "short.hdf5: 'observations' has 1 row(s); a dataset needs at least 2 steps",
             "data", "import", "d4rl", str(short), "--out", str(tmp_path / "raw"))  # fmt: skip
    assert not (tmp_path / "raw").exists()
