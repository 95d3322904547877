"""The `benchmark` artifact: raw timings, a summary table, a bar chart, and the machine it ran on."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import torch

from imlectl.artifacts import Manifest, atomic_directory, write_manifest, write_table
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.cpu_features import has_bf16_kernels, instruction_set

BENCH_KIND = "benchmark"
BENCH_SCHEMA_VERSION = 1
register_kind(
    ArtifactKind(
        BENCH_KIND,
        BENCH_SCHEMA_VERSION,
        "`bench`: planning latency per planner / batch / dtype, or training throughput",
    )
)


def machine_description() -> dict[str, Any]:
    """CPU model, cores, vector ISA, bf16 kernels, torch version and threads: what a timing means depends on them."""
    cpu = platform.processor() or "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "isa": instruction_set(),
        "bf16_kernels": has_bf16_kernels(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "python": platform.python_version(),
    }


def plot_planning_summary(summary: list[dict[str, Any]], out: Path, title: str) -> None:
    """Horizontal bars of median latency (log scale) per planner / batch / dtype."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [
        f"{s['planner']} · K={s['batch']} · {s['dtype']} · {s.get('graph', 'eager')}"
        + (f" · {s['layout']}" if s.get("layout", "channels-first") != "channels-first" else "")
        for s in summary
    ]
    medians = [s["median_ms"] for s in summary]
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(summary) + 1.2))
    ax.barh(labels, medians, color="tab:blue")
    for y, value in enumerate(medians):
        ax.text(value, y, f" {value:.2f} ms", va="center", fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("median latency per plan (ms, log scale)")
    ax.invert_yaxis()
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def write_bench(
    out: Path,
    config: dict[str, Any],
    summary: list[dict[str, Any]],
    rows: dict[str, list] | None = None,
    plot_title: str | None = None,
) -> None:
    """Write the benchmark artifact atomically."""
    with atomic_directory(Path(out), BENCH_KIND) as tmp:
        write_table(tmp / "summary.parquet", {k: [s[k] for s in summary] for k in summary[0]})
        if rows is not None:
            write_table(tmp / "timings.parquet", rows)
        if plot_title is not None:
            plot_planning_summary(summary, tmp / "latency.png", plot_title)
        manifest = Manifest(BENCH_KIND, BENCH_SCHEMA_VERSION, "bench", config | {"machine": machine_description()})
        write_manifest(tmp, manifest)
