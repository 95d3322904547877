"""Parquet tables, readable by pandas, polars and DuckDB as they are."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from imlectl.errors import ArtifactError


def write_table(path: Path, columns: Mapping[str, Sequence] | pa.Table) -> None:
    """Write a table given as a pyarrow Table or a mapping of column name -> values."""
    table = columns if isinstance(columns, pa.Table) else pa.table(dict(columns))
    pq.write_table(table, path, compression="zstd")


def read_table(path: Path, required: Sequence[str] = ()) -> pa.Table:
    """Read a Parquet table and check that the required columns are there."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no such Parquet file")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise ArtifactError(f"{path}: not a readable Parquet file ({exc})") from None
    missing = [name for name in required if name not in table.column_names]
    if missing:
        raise ArtifactError(f"{path}: missing column(s) {', '.join(missing)}")
    return table
