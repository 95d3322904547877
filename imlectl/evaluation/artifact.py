"""What every evaluation artifact holds, written and read in one place for the three kinds (kinds.py).

An evaluation folder has its kind's tables (`episodes.parquet` or `scenes.parquet`, `latency.parquet`, ...),
`summary.parquet` (the summary's one row, imlectl/evaluation/summaries.py), `rollouts.hdf5` and a manifest
whose config holds the run's settings and, under "summary", the same row. Each kind's module says what goes
in its tables (results.py, locomotion.py, navigation.py).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa

from imlectl.artifacts import Manifest, atomic_directory, read_table, write_arrays, write_manifest, write_table
from imlectl.evaluation.summaries import S, Summary
from imlectl.planners.base import PlanTimings

SUMMARY_FILE: Final[str] = "summary.parquet"
LATENCY_FILE: Final[str] = "latency.parquet"
ROLLOUTS_FILE: Final[str] = "rollouts.hdf5"
STAGE_COLUMNS: Final[tuple[str, ...]] = ("generate_ms", "refine_ms", "select_ms", "total_ms")  # a plan's timings


def write_evaluation(
    out: Path,
    kind: tuple[str, int],
    config: Mapping[str, Any],
    summary: Summary,
    inputs: Sequence[dict[str, str]],
    *,
    tables: Mapping[str, Mapping[str, Sequence] | pa.Table],
    rollouts: Mapping[str, np.ndarray],
    rollout_attrs: Mapping[str, object] | None = None,
) -> None:
    """Write an evaluation artifact of `kind` (name, schema version) to `out` atomically: `tables` (file name ->
    columns), the summary row, the rollouts and the manifest (`config` with the summary under "summary")."""
    name, version = kind
    row = summary.row()
    with atomic_directory(Path(out), name, [Path(r["path"]) for r in inputs]) as tmp:
        for file, columns in tables.items():
            write_table(tmp / file, columns)
        write_table(tmp / SUMMARY_FILE, {column: [value] for column, value in row.items()})
        write_arrays(tmp / ROLLOUTS_FILE, rollouts, attrs=rollout_attrs)
        write_manifest(tmp, Manifest(name, version, "eval", dict(config) | {"summary": row}, list(inputs)))


def read_summary(path: Path, cls: type[S]) -> S:
    """The summary of the evaluation artifact at `path`, read as `cls` from its `summary.parquet`."""
    return cls.from_row(read_table(Path(path) / SUMMARY_FILE).to_pylist()[0], str(path))


def plan_stages(timings: PlanTimings) -> tuple[float, float, float, float]:
    """A plan's timings in STAGE_COLUMNS' order."""
    return timings.generate_ms, timings.refine_ms, timings.select_ms, timings.total_ms


def stage_columns(plan_ms: np.ndarray) -> dict[str, np.ndarray]:
    """The latency table's timing columns of plans (N, 4): generate, refine, select and total ms."""
    return {name: plan_ms[:, j] for j, name in enumerate(STAGE_COLUMNS)}
