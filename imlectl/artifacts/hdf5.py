"""HDF5 tensors: gzip-compressed, chunked, with no timestamps so the same data gives the same bytes."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import h5py
import numpy as np

from imlectl.errors import ArtifactError


def write_arrays(path: Path, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, object] | None = None) -> None:
    """Write named arrays (slash-separated names make groups, as D4RL's `infos/goal`)."""
    with h5py.File(path, "w", track_order=True) as handle:
        for name, value in (attrs or {}).items():
            handle.attrs[name] = value
        for name in sorted(arrays):
            array = np.asarray(arrays[name])
            chunks = True if array.ndim and array.size else None
            handle.create_dataset(
                name,
                data=array,
                compression="gzip" if chunks else None,
                compression_opts=4 if chunks else None,
                chunks=chunks,
                track_times=False,
            )


def read_arrays(path: Path, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """Read arrays by name (all datasets when `names` is None); one clear error when one is absent."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no such HDF5 file")
    try:
        with h5py.File(path, "r") as handle:
            if names is None:
                found: list[str] = []
                handle.visititems(lambda key, obj: found.append(key) if isinstance(obj, h5py.Dataset) else None)
                names = found
            out = {}
            for name in names:
                if name not in handle:
                    raise ArtifactError(f"{path}: missing dataset {name!r}")
                out[name] = handle[name][()]
            return out
    except OSError as exc:
        raise ArtifactError(f"{path}: not a readable HDF5 file ({exc})") from None
