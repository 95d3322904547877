"""Training runs in a report: a table of each run's settings and speed, and their loss curves on one plot.

This is how two runs' curves are compared, e.g. the fast settings (bf16, channels-last, compiled) against
the float32 baseline on the same data and seed (docs/benchmarks.md).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imlectl.artifacts import read_table  # noqa: E402
from imlectl.errors import ArtifactError  # noqa: E402
from imlectl.models.checkpoint import CheckpointInfo, read_checkpoint_info  # noqa: E402

TRAIN_LOG = "train_log.parquet"


def _log(path: Path) -> dict[str, list[float]]:
    log_path = Path(path) / TRAIN_LOG
    if not log_path.exists():
        raise ArtifactError(f"{path}: a checkpoint without {TRAIN_LOG} (no step logged yet: see train.log_every)")
    return read_table(log_path, required=("step", "loss", "steps_per_s")).to_pydict()


def _settings(info: CheckpointInfo) -> str:
    train = info.run.train
    parts = [train.precision, train.layout] + (["compiled"] if train.compile else [])
    return " · ".join(parts)


def training_table(paths: list[Path]) -> str:
    """One Markdown row per run: family, preset task, settings, steps, final and best logged loss, steps/s."""
    lines = [
        "| run | family | task | settings | seed | steps | loss (last log) | loss (min) | steps/s (median) |",
        "|---|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for path in paths:
        info, log = read_checkpoint_info(path), _log(path)
        lines.append(
            f"| {Path(path).name} | {info.family} | {info.run.task.name} | {_settings(info)} | {info.seed} | "
            f"{info.step:,} | {log['loss'][-1]:.4f} | {min(log['loss']):.4f} | "
            f"{float(np.median(log['steps_per_s'])):.2f} |"
        )
    return "\n".join(lines)


def plot_training_curves(paths: list[Path], out: Path) -> None:
    """The logged training loss of every run against its step, on one log-scale plot."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for path in paths:
        info, log = read_checkpoint_info(path), _log(path)
        ax.plot(log["step"], log["loss"], lw=1.2, label=f"{Path(path).name} ({_settings(info)})")
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("training loss (log window mean)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
