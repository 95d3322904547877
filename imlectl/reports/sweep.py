"""A sweep's results aggregated over seeds: one row per grid point of the other axes, each metric mean ± s.e."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from imlectl.evaluation.stats import mean_and_stderr
from imlectl.sweep.results import SweepResults, read_results


def aggregate(results: SweepResults) -> list[dict[str, Any]]:
    """Per combination of the axes other than `over` (in first-seen order): the axes' values, the done and failed
    job counts, and for each metric the mean and standard error over the done jobs that have it."""
    config = results.config
    over, metrics = config["over"], config["metrics"]
    axes = [axis for axis in config["axes"] if axis != over]
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in results.table.to_pylist():
        groups.setdefault(tuple(row.get(axis) for axis in axes), []).append(row)
    rows = []
    for key, members in groups.items():
        done = [row for row in members if row["status"] == "done"]
        row: dict[str, Any] = dict(zip(axes, key, strict=True)) | {
            "done": len(done),
            "failed": len(members) - len(done),
        }
        for metric in metrics:
            values = [row[metric] for row in done if _number(row.get(metric))]
            row[metric] = mean_and_stderr(np.array(values)) + (len(values),) if values else None
        rows.append(row)
    return rows


def sweep_table(results: SweepResults) -> str:
    """The Markdown table of `aggregate`: metric cells `mean ± s.e. (n)`."""
    config = results.config
    axes = [axis for axis in config["axes"] if axis != config["over"]]
    header = [*axes, f"{config['over']}s done", "failed", *config["metrics"]]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(axes) + "---:|" * (len(header) - len(axes))]
    for row in aggregate(results):
        cells = [str(row[axis]) for axis in axes] + [str(row["done"]), str(row["failed"])]
        for metric in config["metrics"]:
            stat = row[metric]
            cells.append("-" if stat is None else f"{stat[0]:.3f} ± {stat[1]:.3f}" + _count(stat[2], row["done"]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sweep_sections(path: Path) -> list[str]:
    """The report's section of one sweep folder: the aggregated table and the failed jobs."""
    results = read_results(path)
    config = results.config
    sections = [f"## Sweep `{Path(path).name}`", ""]
    if config.get("description"):
        sections += [config["description"], ""]
    sections += [
        sweep_table(results),
        "",
        f"Each metric is the mean ± standard error over the done jobs of the row's {config['over']}s (sample std / "
        f"sqrt(n); 0 for one), from the summary of each job's `{config['result_stage']}` stage; a count in brackets "
        f"when fewer jobs have the metric. All rows: `{Path(path).name}/results.parquet`.",
        "",
    ]
    failed = [row for row in results.table.to_pylist() if row["status"] != "done"]
    if failed:
        sections += ["### Failed jobs", ""]
        sections += [
            f"- `{row['job']}` ({row['attempts']} attempts): {row['error']} (log `{row['log']}`)" for row in failed
        ]
        sections += [""]
    return sections


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _count(have: int, done: int) -> str:
    return "" if have == done else f" ({have})"
