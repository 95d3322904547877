"""Reading an `eth-ucy-windows` artifact (written by imlectl/datasets/eth_ucy/prepare.py) back as arrays."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imlectl.artifacts import read_arrays, read_manifest, read_table
from imlectl.datasets.eth_ucy.prepare import NAV_WINDOWS_KIND
from imlectl.errors import DataError


def read_nav_windows(path: Path, split: str | None = None) -> tuple[dict[str, np.ndarray], Any, dict[str, Any]]:
    """(arrays, index table as pandas, manifest config) of an `eth-ucy-windows` artifact, optionally one split."""
    path = Path(path)
    manifest = read_manifest(path, NAV_WINDOWS_KIND)
    index = read_table(path / "index.parquet", required=("window_id", "split")).to_pandas()
    arrays = read_arrays(path / "windows.hdf5")
    if split is not None:
        keep = (index.split == split).to_numpy()
        if not keep.any():
            raise DataError(f"{path}: no {split} windows")
        arrays = {name: value[keep] for name, value in arrays.items()}
        index = index[keep].reset_index(drop=True)
    return arrays, index, manifest.config
