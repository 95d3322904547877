"""Comparing evaluation artifacts: the same results, timings aside (the `--workers` tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from imlectl.artifacts import read_arrays, read_manifest, read_table
from imlectl.evaluation.kinds import EVALUATION_KINDS

TIMINGS = ("_ms", "plans_per_s")  # columns and summary keys that measure time, not results


def _untimed(table: pa.Table) -> dict[str, list]:
    return {name: table.column(name).to_pylist() for name in table.column_names if not name.endswith(TIMINGS)}


def assert_same_results(one: Path, two: Path) -> None:
    """Two evaluation artifacts hold the same results: every table but its timings, every array, the config."""
    tables = sorted(path.name for path in one.glob("*.parquet"))
    assert tables == sorted(path.name for path in two.glob("*.parquet"))
    for name in tables:
        assert _untimed(read_table(one / name)) == _untimed(read_table(two / name)), name
    arrays, others = read_arrays(one / "rollouts.hdf5"), read_arrays(two / "rollouts.hdf5")
    assert arrays.keys() == others.keys()
    for key, value in arrays.items():
        assert np.array_equal(value, others[key]), key
    configs = [read_manifest(path, EVALUATION_KINDS).config for path in (one, two)]
    assert (configs[0]["workers"], configs[1]["workers"]) == (1, 2)
    for config in configs:
        config["summary"] = {k: v for k, v in config["summary"].items() if not k.endswith(TIMINGS)}
        del config["workers"]
    assert configs[0] == configs[1]
