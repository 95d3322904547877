"""The raw trajectories artifact: one `data.hdf5` with D4RL's key names, plus the manifest.

A real D4RL file (maze2d-*-v1, locomotion *-v2) and a locally generated Maze2D dataset share this
layout, so every later stage reads either the same way.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from imlectl.artifacts import Manifest, atomic_directory, read_arrays, read_manifest, write_arrays, write_manifest
from imlectl.artifacts.manifest import check_schema
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.errors import DataError

TRAJECTORIES_KIND = "trajectories"
TRAJECTORIES_SCHEMA_VERSION = 1
register_kind(
    ArtifactKind(
        TRAJECTORIES_KIND,
        TRAJECTORIES_SCHEMA_VERSION,
        "raw trajectories with D4RL's key names (`data.hdf5`), imported, downloaded or generated",
    )
)
RAW_FILE = "data.hdf5"

# Keys every D4RL file has; per-step arrays share their first dimension N.
REQUIRED_KEYS: tuple[str, ...] = ("observations", "actions", "rewards", "terminals", "timeouts")
# Optional per-step keys we keep when present (Maze2D has infos/*, locomotion also next_observations).
OPTIONAL_KEYS: tuple[str, ...] = (
    "next_observations",
    "infos/goal",
    "infos/qpos",
    "infos/qvel",
    "infos/action_log_probs",
)
_FLOAT_KEYS = (
    "observations",
    "actions",
    "rewards",
    "next_observations",
    "infos/goal",
    "infos/qpos",
    "infos/qvel",
    "infos/action_log_probs",
)

# The rank of each per-step key whose rank is fixed (the others must be at least 1-D).
_RANKS = {"observations": 2, "actions": 2, "next_observations": 2, "rewards": 1, "terminals": 1, "timeouts": 1}


def validate_d4rl_arrays(arrays: Mapping[str, np.ndarray], source: Path | str) -> dict[str, np.ndarray]:
    """Check keys, shapes, dtypes and finiteness; return the arrays in canonical dtypes.

    Raises DataError naming `source` and the first problem found.
    """
    missing = [key for key in REQUIRED_KEYS if key not in arrays]
    if missing:
        raise DataError(f"{source}: missing D4RL key(s) {', '.join(missing)}")
    for key in REQUIRED_KEYS + OPTIONAL_KEYS:
        rank, wanted = np.ndim(arrays.get(key, ())), _RANKS.get(key)
        if key in arrays and (rank == 0 or wanted not in (None, rank)):
            raise DataError(
                f"{source}: {key!r} must be {wanted or 'at least 1'}-D, found shape {np.shape(arrays[key])}"
            )
    count = len(arrays["observations"])
    if count < 2:
        raise DataError(f"{source}: 'observations' has {count} row(s); a dataset needs at least 2 steps")
    out: dict[str, np.ndarray] = {}
    for key in REQUIRED_KEYS + OPTIONAL_KEYS:
        if key not in arrays:
            continue
        value = np.asarray(arrays[key])
        if value.shape[:1] != (count,):
            raise DataError(f"{source}: {key!r} has {value.shape[0]} rows, 'observations' has {count}")
        if key in _FLOAT_KEYS:
            if not np.issubdtype(value.dtype, np.number):
                raise DataError(f"{source}: {key!r} must be numeric, found dtype {value.dtype}")
            value = value.astype(np.float32, copy=False)
            bad = ~np.isfinite(value)
            if bad.any():
                row = int(np.argwhere(bad)[0][0])
                raise DataError(f"{source}: {key!r} has {int(bad.sum())} NaN/inf value(s), first at row {row}")
        else:
            if value.dtype != bool:
                flags = np.issubdtype(value.dtype, np.number) and np.isin(value, (0, 1))
                if not np.all(flags):
                    row = 0 if np.ndim(flags) == 0 else int(np.argwhere(~flags)[0][0])
                    raise DataError(f"{source}: {key!r} must be boolean or 0/1, found {value[row]} at row {row}")
            value = value.astype(bool, copy=False)
        out[key] = value
    return out


def write_raw_artifact(
    out: Path,
    arrays: Mapping[str, np.ndarray],
    *,
    stage: str,
    config: dict[str, Any],
    inputs: list[dict[str, str]] | None = None,
) -> Path:
    """Validate and atomically write a raw trajectories artifact; `config` must name the `env`."""
    clean = validate_d4rl_arrays(arrays, out)
    with atomic_directory(Path(out), TRAJECTORIES_KIND, [Path(r["path"]) for r in inputs or []]) as tmp:
        write_arrays(tmp / RAW_FILE, clean)
        manifest = Manifest(
            kind=TRAJECTORIES_KIND,
            schema_version=TRAJECTORIES_SCHEMA_VERSION,
            stage=stage,
            config=dict(config),
            inputs=inputs or [],
        )
        write_manifest(tmp, manifest)
    return Path(out)


def read_raw_artifact(path: Path) -> tuple[Manifest, dict[str, np.ndarray]]:
    """Read a raw trajectories artifact and re-validate its arrays."""
    path = Path(path)
    manifest = read_manifest(path, TRAJECTORIES_KIND)
    check_schema(path, manifest, TRAJECTORIES_SCHEMA_VERSION)
    arrays = read_arrays(path / RAW_FILE)
    return manifest, validate_d4rl_arrays(arrays, path / RAW_FILE)
