"""The paper's Fig. 4: median per-plan latency of each planner, split into generator / guidance / selection.

Rows come from evaluation artifacts (Maze2D or UCY) or plan benchmarks. For an evaluation, each stage's
median is taken on its own over the per-plan rows of `latency.parquet` (generate_ms, refine_ms, select_ms),
with the summary's columns as the fallback; a benchmark's summary already holds these medians per planner /
batch / dtype. Guidance is the artifacts' `refine_ms` (MPPI or cost-guided refinement). The total is the sum of
the three medians, so it can differ from the measured median of the whole plan, kept beside it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imlectl.artifacts import read_manifest, read_table  # noqa: E402
from imlectl.artifacts.manifest import check_schema  # noqa: E402
from imlectl.errors import ArtifactError  # noqa: E402
from imlectl.evaluation.bench_results import BENCH_KIND, BENCH_SCHEMA_VERSION  # noqa: E402
from imlectl.evaluation.kinds import EVALUATION_KINDS  # noqa: E402
from imlectl.families import canonical_planner  # noqa: E402

STAGES: Final[tuple[tuple[str, str, str], ...]] = (
    # (LatencyRow attribute, legend label, colour)
    ("generate_ms", "generator", "tab:blue"),
    ("guidance_ms", "guidance (refinement)", "tab:orange"),
    ("select_ms", "selection", "tab:green"),
)
# artifact column of each stage, in STAGES order
COLUMNS: Final[tuple[str, ...]] = ("generate_ms", "refine_ms", "select_ms")
AUTO_LOG_RATIO: Final[float] = 20.0  # log x axis when the slowest total is this many times the fastest
# The planners that ran without a checkpoint in artifacts written before they recorded whether theirs needed one
# (an evaluation's config "checkpoint", a benchmark row's "needs_checkpoint"); a fact about those old artifacts.
LEGACY_CHECKPOINT_FREE: Final[tuple[str, ...]] = ("straight", "mppi")


@dataclass(frozen=True)
class LatencyRow:
    """One bar: a planner's median per-plan milliseconds by stage, and what it was measured on."""

    label: str
    generate_ms: float
    guidance_ms: float
    select_ms: float
    planner: str = ""
    task: str = ""
    batch: int | None = None
    dtype: str | None = None
    measured_ms: float | None = None  # median of the measured per-plan time (wall, or total for Maze2D)
    threads: int | None = None
    source: str = ""
    needs_checkpoint: bool = False  # the planner samples a trained network (not straight or mppi)

    @property
    def total_ms(self) -> float:
        return self.generate_ms + self.guidance_ms + self.select_ms


def row_label(planner: str, task: str, batch: int | None = None, dtype: str | None = None) -> str:
    """`planner · task · K=batch`, plus the dtype when it is not fp32."""
    parts = [planner, task] + ([f"K={batch}"] if batch is not None else [])
    return " · ".join(parts + ([dtype] if dtype and dtype != "fp32" else []))


def _needs_checkpoint(recorded: bool | None, planner: str) -> bool:
    """Whether the planner of a row needs a checkpoint: what its artifact `recorded`, or, for an artifact
    written before it recorded that (`recorded` None), every planner but LEGACY_CHECKPOINT_FREE."""
    return planner not in LEGACY_CHECKPOINT_FREE if recorded is None else bool(recorded)


def _median(values: Sequence[Any]) -> float:
    return float(np.median(np.asarray(values, dtype=np.float64)))


def evaluation_latency_row(path: Path) -> LatencyRow | None:
    """The row of one evaluation artifact, or None when it holds no generate / refine / select timings."""
    path = Path(path)
    manifest = read_manifest(path, EVALUATION_KINDS)
    check_schema(path, manifest)
    config = manifest.config
    summary = read_table(path / "summary.parquet").to_pylist()[0]
    latency = read_table(path / "latency.parquet") if (path / "latency.parquet").is_file() else None
    names = set(latency.column_names) if latency is not None and latency.num_rows else set()
    if names.issuperset(COLUMNS):
        stages = [_median(latency.column(c).to_pylist()) for c in COLUMNS]
    elif all(summary.get(c) is not None for c in COLUMNS):
        stages = [float(summary[c]) for c in COLUMNS]
    else:
        return None
    measured = next((_median(latency.column(c).to_pylist()) for c in ("wall_ms", "total_ms") if c in names), None)
    if measured is None and summary.get("latency_median_ms") is not None:
        measured = float(summary["latency_median_ms"])
    planner = canonical_planner(str(config.get("planner", summary.get("planner"))))  # an alias: its planner
    task = str(config.get("task", summary.get("task")))
    batch = config.get("batch", config.get("num_candidates"))
    batch = None if batch is None else int(batch)
    dtype = config.get("dtype")
    return LatencyRow(
        row_label(planner, task, batch, dtype),
        *stages,
        planner=planner,
        task=task,
        batch=batch,
        dtype=dtype,
        measured_ms=measured,
        threads=config.get("threads"),
        source=str(path),
        needs_checkpoint=_needs_checkpoint(
            config["checkpoint"] is not None if "checkpoint" in config else None, planner
        ),
    )


def bench_latency_rows(path: Path) -> list[LatencyRow]:
    """One row per planner / batch / dtype of a plan benchmark (`imlectl bench` without --train)."""
    path = Path(path)
    manifest = read_manifest(path, BENCH_KIND)
    check_schema(path, manifest, BENCH_SCHEMA_VERSION)
    config = manifest.config
    if config.get("mode") != "plan":
        raise ArtifactError(f"{path}: a {config.get('mode')!r} benchmark has no plan latency; pass a plan benchmark")
    task = str(config.get("task"))
    rows = []
    table = read_table(path / "summary.parquet", required=("planner", "batch", "dtype", *COLUMNS)).to_pylist()
    table = [{**s, "planner": canonical_planner(s["planner"])} for s in table]  # an alias: its planner
    for s in table:
        batch = int(s["batch"])
        graphs = {r.get("graph", "eager") for r in table if r["planner"] == s["planner"]}
        graph = s.get("graph", "eager")  # named where the planner was timed in several (eager, compiled)
        layout = s.get("layout", "channels-first")
        suffix = (f" · {graph}" if len(graphs) > 1 else "") + (f" · {layout}" if layout != "channels-first" else "")
        rows.append(
            LatencyRow(
                row_label(s["planner"], task, batch, s["dtype"]) + suffix,
                *(float(s[c]) for c in COLUMNS),
                planner=s["planner"],
                task=task,
                batch=batch,
                dtype=s["dtype"],
                measured_ms=None if s.get("median_ms") is None else float(s["median_ms"]),
                threads=config.get("machine", {}).get("threads"),
                source=str(path),
                needs_checkpoint=_needs_checkpoint(s.get("needs_checkpoint"), s["planner"]),
            )
        )
    return rows


def latency_rows(paths: Sequence[Path]) -> list[LatencyRow]:
    """The rows of evaluation and plan-benchmark artifacts, in input order; a repeated label gets its folder."""
    rows: list[LatencyRow] = []
    for path in paths:
        if read_manifest(Path(path), (*EVALUATION_KINDS, BENCH_KIND)).kind == BENCH_KIND:
            rows += bench_latency_rows(path)
        elif (row := evaluation_latency_row(path)) is not None:
            rows.append(row)
    labels = [r.label for r in rows]
    return [replace(r, label=f"{r.label} ({Path(r.source).name})") if labels.count(r.label) > 1 else r for r in rows]


def plot_latency_split(
    rows: Sequence[LatencyRow], out: Path, *, log_x: bool | None = None, title: str = "Latency split per plan"
) -> Path:
    """A stacked horizontal bar per row (generator, guidance, selection), labelled with its total in ms.

    `log_x` None picks a log x axis when the slowest total is at least AUTO_LOG_RATIO times the fastest; on a
    log axis the bar labels add each stage's share of the total in % (generator/guidance/selection).
    """
    if not rows:
        raise ValueError("plot_latency_split needs at least one row")
    totals = np.array([r.total_ms for r in rows])
    positive = totals[totals > 0]
    if log_x is None:
        log_x = positive.size > 0 and positive.max() / positive.min() >= AUTO_LOG_RATIO
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(rows) + 1.6), layout="constrained")
    y = np.arange(len(rows))
    left = np.zeros(len(rows))
    for attr, name, colour in STAGES:
        widths = np.array([getattr(r, attr) for r in rows])
        ax.barh(y, widths, left=left, color=colour, label=name, height=0.6)
        left = left + widths
    for i, (row, total) in enumerate(zip(rows, totals, strict=True)):
        shares = "/".join(f"{100 * getattr(row, a) / total:.0f}" for a, _, _ in STAGES) if total > 0 else ""
        text = f" {total:.2f} ms" + (f" ({shares} %)" if log_x and shares else "")
        ax.text(total, i, text, va="center", fontsize=8)
    ax.set_yticks(y, [r.label for r in rows], fontsize=8)
    ax.invert_yaxis()
    if log_x and positive.size:
        # the first stage starts at 0: begin the axis a decade-aligned step below the smallest first segment
        firsts = [next((v for v in (getattr(r, a) for a, _, _ in STAGES) if v > 0), None) for r in rows]
        low = min(v for v in firsts if v is not None)
        start, end = math.floor(math.log10(low / 2)), math.log10(positive.max())
        ax.set_xscale("log")
        ax.set_xlim(10**start, 10 ** (end + 0.45 * (end - start)))  # room for the labels at the bar ends
        ax.set_xlabel("median ms per plan (log scale; % = share of generator / guidance / selection)")
    else:
        ax.set_xlim(0, max(float(totals.max()), 1e-9) * 1.3)
        ax.set_xlabel("median ms per plan")
    fig.legend(loc="outside lower center", ncol=len(STAGES), fontsize=8, frameon=False)
    ax.set_title(title, fontsize=10)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
