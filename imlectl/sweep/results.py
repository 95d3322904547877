"""The sweep folder as an artifact (kind `sweep`): its spec, and `results.parquet`, one row per job.

The manifest lists `spec.toml` from the start and `results.parquet` once the grid has run; the stages' own
artifacts under `setup/` and `jobs/` carry their own manifests. A row holds the job id, its axes' values, its
status (done or failed), attempts, whether its artifacts were reused from an earlier run, the error and log of a
failed job, and the summary of its result stage's artifact when that is an evaluation (a summary column named
like one of these gets the prefix `summary_`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from imlectl.artifacts import Manifest, atomic_file, file_sha256, input_record, read_manifest, read_table, write_table
from imlectl.artifacts.atomic import MANIFEST_NAME
from imlectl.artifacts.manifest import check_schema
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.errors import ArtifactError
from imlectl.evaluation.kinds import EVALUATION_KINDS
from imlectl.sweep.plan import Unit
from imlectl.sweep.spec import RESULT_COLUMNS, Spec

SWEEP_KIND = "sweep"
SWEEP_SCHEMA_VERSION = 1
register_kind(
    ArtifactKind(
        SWEEP_KIND,
        SWEEP_SCHEMA_VERSION,
        "`sweep`: its spec, its stages' artifacts and `results.parquet`, one row per job",
    )
)
SPEC_FILE = "spec.toml"
RESULTS_FILE = "results.parquet"


@dataclass(frozen=True)
class SweepResults:
    """A sweep folder's results read back: its manifest's config (axes, over, metrics) and the table."""

    path: Path
    config: dict[str, Any]
    table: pa.Table


def start_sweep(sweep: Path, spec: Spec) -> None:
    """Copy the spec into the sweep folder and write its manifest (no results yet), atomically."""
    with atomic_file(Path(sweep) / SPEC_FILE, ".toml") as tmp:
        tmp.write_bytes(spec.path.read_bytes())
    _write_manifest(sweep, spec, [SPEC_FILE])


def job_row(spec: Spec, job: Unit, failure: str | None, log: str | None, attempts: int, reused: bool) -> dict:
    """The results row of a job: its point, status and, when done, its result stage's evaluation summary."""
    row: dict[str, Any] = {"job": job.id, **job.point, "status": "failed" if failure else "done"}
    row |= {"attempts": attempts, "reused": reused, "error": failure, "log": log}
    out = next(stage.out for stage in job.stages if stage.name == spec.result_stage)
    if failure is None and read_manifest(out).kind in EVALUATION_KINDS:
        summary = read_table(out / "summary.parquet").to_pylist()[0]
        row |= {(f"summary_{key}" if key in row else key): value for key, value in summary.items()}
    return row


def write_results(sweep: Path, spec: Spec, rows: list[dict]) -> Path:
    """Write `results.parquet` atomically, then the manifest that lists it."""
    path = Path(sweep) / RESULTS_FILE
    with atomic_file(path, ".parquet") as tmp:
        write_table(tmp, _table(rows))
    _write_manifest(sweep, spec, [SPEC_FILE, RESULTS_FILE])
    return path


def read_results(path: Path) -> SweepResults:
    """Read a sweep folder's results; ArtifactError (one line) when it has none yet."""
    manifest = read_manifest(path, SWEEP_KIND)
    check_schema(path, manifest, SWEEP_SCHEMA_VERSION)
    if RESULTS_FILE not in manifest.files:
        raise ArtifactError(f"{path}: the sweep has no results yet; run `imlectl sweep` to its end")
    return SweepResults(Path(path), manifest.config, read_table(Path(path) / RESULTS_FILE, RESULT_COLUMNS[:2]))


def _table(rows: list[dict]) -> pa.Table:
    """Rows -> a table with every key of every row (None where a row lacks one); mixed types become strings."""
    names = list(dict.fromkeys(key for row in rows for key in row))
    columns = {}
    for name in names:
        values = [row.get(name) for row in rows]
        try:
            columns[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            columns[name] = pa.array([None if v is None else str(v) for v in values], pa.string())
    return pa.table(columns)


def _write_manifest(sweep: Path, spec: Spec, files: list[str]) -> None:
    sweep = Path(sweep)
    config = {
        "description": spec.description,
        "axes": list(spec.grid),
        "over": spec.over,
        "metrics": spec.metrics,
        "result_stage": spec.result_stage,
    }
    manifest = Manifest(
        SWEEP_KIND,
        SWEEP_SCHEMA_VERSION,
        "sweep",
        config,
        [input_record(spec.path)],
        {name: file_sha256(sweep / name) for name in files},
    )
    with atomic_file(sweep / MANIFEST_NAME, ".json") as tmp:
        tmp.write_text(json.dumps(asdict(manifest), indent=2, sort_keys=True) + "\n")
