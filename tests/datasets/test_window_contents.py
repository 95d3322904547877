"""A windows artifact whose contents break its invariants is one clear line, before any training: NaN rows,
window starts out of range, an index that does not list every window."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from imlectl.artifacts import read_arrays, read_manifest, read_table, write_arrays, write_manifest, write_table
from imlectl.cli import main
from imlectl.datasets.windows import INDEX_FILE, WINDOWS_FILE, load_windows
from imlectl.errors import DataError


def _tampered(source: Path, out: Path, arrays=None, index=None) -> Path:
    """A copy of a windows artifact with its arrays or index replaced, re-hashed so that only the contents are wrong."""
    shutil.copytree(source, out)
    if arrays is not None:
        write_arrays(out / WINDOWS_FILE, arrays)
    if index is not None:
        write_table(out / INDEX_FILE, index)
    write_manifest(out, read_manifest(source))
    return out


def _arrays(windows: Path) -> dict[str, np.ndarray]:
    return read_arrays(windows / WINDOWS_FILE, ["trajectories", "starts", "normalizer/low", "normalizer/high"])


def test_nan_rows_are_refused_before_training(umaze_windows: Path, tmp_path: Path, capsys) -> None:
    arrays = _arrays(umaze_windows)
    arrays["trajectories"] = arrays["trajectories"].copy()
    arrays["trajectories"][7, 2] = np.nan
    bad = _tampered(umaze_windows, tmp_path / "w", arrays=arrays)
    with pytest.raises(DataError, match=r"windows.hdf5: trajectories hold 1 non-finite values \(first in row 7\)"):
        load_windows(bad)
    args = ["train", "--preset", "maze2d-umaze", "--data", str(bad), "--out", str(tmp_path / "run")]
    args += [a for s in ["task.horizon=32", "model.dim_mults=[1, 2]"] for a in ("--set", s)]
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2 and not (tmp_path / "run").exists()
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "non-finite" in lines[0]


@pytest.mark.parametrize("start", [-1, 10**9])
def test_window_starts_outside_the_rows_are_refused(umaze_windows: Path, tmp_path: Path, start: int) -> None:
    arrays = _arrays(umaze_windows)
    arrays["starts"] = arrays["starts"].copy()
    arrays["starts"][3] = start
    bad = _tampered(umaze_windows, tmp_path / "w", arrays=arrays)
    with pytest.raises(DataError, match="window starts must lie in"):
        load_windows(bad)


def test_an_index_missing_windows_is_refused(umaze_windows: Path, tmp_path: Path) -> None:
    index = read_table(umaze_windows / INDEX_FILE).slice(0, 10)
    bad = _tampered(umaze_windows, tmp_path / "w", index=index)
    with pytest.raises(DataError, match=r"index.parquet: must list window ids 0\.\.\d+ once each, found 10 rows"):
        load_windows(bad)
