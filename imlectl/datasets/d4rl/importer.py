"""Import a D4RL-format HDF5 file (official or generated elsewhere) into a raw trajectories artifact.

Only the keys of the raw schema (`schema.REQUIRED_KEYS` and `schema.OPTIONAL_KEYS`) are read; anything else
in the file (the locomotion files' `metadata/*`, for instance) is ignored. Older files without `timeouts`
get an all-False `timeouts` (no episode was cut by a time limit), which is logged and noted in the
manifest's config; every other required key must be present.
"""

from __future__ import annotations

import logging
from pathlib import Path

import h5py
import numpy as np

from imlectl.artifacts import file_sha256
from imlectl.datasets.d4rl.catalog import name_for_file
from imlectl.datasets.d4rl.schema import (
    OPTIONAL_KEYS,
    REQUIRED_KEYS,
    validate_d4rl_arrays,
    write_raw_artifact,
)
from imlectl.errors import DataError

logger = logging.getLogger(__name__)


def infer_env(file: Path) -> str:
    """The dataset name for a file: its catalog name if it is an official file, else the file's stem."""
    file = Path(file)
    return name_for_file(file.name) or file.stem


def read_d4rl_file(file: Path) -> dict[str, np.ndarray]:
    """Read the schema's keys present in a D4RL HDF5 file, unvalidated."""
    file = Path(file)
    if not file.is_file():
        raise DataError(f"{file}: no such file")
    try:
        handle = h5py.File(file, "r")
    except OSError:
        raise DataError(f"{file}: not an HDF5 file") from None
    arrays: dict[str, np.ndarray] = {}
    with handle:
        for key in REQUIRED_KEYS + OPTIONAL_KEYS:
            if key in handle and isinstance(handle[key], h5py.Dataset):
                try:
                    arrays[key] = handle[key][()]
                except OSError as exc:
                    raise DataError(f"{file}: cannot read {key!r} ({exc})") from None
    return arrays


def import_d4rl(
    file: Path,
    out: Path,
    *,
    env: str | None = None,
    stage: str = "data import d4rl",
    source: str | None = None,
) -> Path:
    """Validate a D4RL HDF5 file and write it as the raw artifact `out`; return `out`.

    `env` defaults to the name inferred from the file name (`infer_env`); `source` (e.g. the URL the file
    came from) defaults to the file's path and is recorded as the input's path in the manifest.
    """
    file = Path(file)
    arrays = read_d4rl_file(file)
    timeouts_in_file = "timeouts" in arrays
    if not timeouts_in_file and "observations" in arrays:
        logger.warning("%s: no 'timeouts' key; treating every step as not timed out", file)
        arrays["timeouts"] = np.zeros(len(arrays["observations"]), dtype=bool)
    clean = validate_d4rl_arrays(arrays, file)
    digest = file_sha256(file)
    origin = str(source or file)
    config = {
        "env": env or infer_env(file),
        "source": origin,
        "sha256": digest,
        "timeouts_in_file": timeouts_in_file,
    }
    inputs = [{"path": origin, "sha256": digest}]
    return write_raw_artifact(out, clean, stage=stage, config=config, inputs=inputs)
