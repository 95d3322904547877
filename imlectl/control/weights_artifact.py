"""The `weights` artifact: per-window loss weights computed from a windows artifact's returns.

Layout: `weights.parquet` (window_id, weight, return), `histogram.png`, `manifest.json` (the weight config,
the return column used, the median and scale). `imlectl train --weights DIR` reads `weights.parquet`.
For D4RL windows the manifest and the plot also give the weight by the window's step in its episode: a
return-to-go is smaller where the episode starts (the agent is still slow) and where it ends, so the
exponential weights can starve exactly the states every evaluation episode starts from.

Which return: D4RL windows (kind `windows`) carry the discounted return-to-go (`return_to_go`, discount
0.99); ETH/UCY navigation windows (kind `eth-ucy-windows`) carry the CBF safety return (`safety_return`),
and only their train split is weighted (the test split is the evaluation set and is never trained on).
The kinds are named here as strings: control sits below datasets and does not import them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Final

import numpy as np

from imlectl.artifacts import (
    Manifest,
    atomic_directory,
    input_record,
    read_manifest,
    read_table,
    write_manifest,
    write_table,
)
from imlectl.artifacts.manifest import check_schema
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.control.reward_weights import WeightConfig, compute_weights, summarize_weights
from imlectl.errors import DataError

WEIGHTS_KIND: Final[str] = "weights"
WEIGHTS_SCHEMA_VERSION: Final[int] = 1
register_kind(
    ArtifactKind(
        WEIGHTS_KIND,
        WEIGHTS_SCHEMA_VERSION,
        "per-window loss weights (`weights.parquet`) with a histogram",
        "imlectl.cli.inspectors:weights",
    )
)
WEIGHTS_FILE: Final[str] = "weights.parquet"
HISTOGRAM_FILE: Final[str] = "histogram.png"
INDEX_FILE: Final[str] = "index.parquet"
# windows kind -> (return column of its index.parquet, split to weight or None for all rows)
RETURN_SOURCES: Final[dict[str, tuple[str, str | None]]] = {
    "windows": ("return_to_go", None),
    "eth-ucy-windows": ("safety_return", "train"),
}
# the windows' first step in their episode, grouped for the manifest's weight_by_episode_step: [low, high)
EPISODE_STEP_BINS: Final[dict[str, tuple[int, int | None]]] = {
    "0": (0, 1),
    "1-9": (1, 10),
    "10-49": (10, 50),
    "50-99": (50, 100),
    "100+": (100, None),
}


@dataclass(frozen=True)
class WindowReturns:
    """The windows to weight: ids, returns, the windows' manifest, the return column, and for D4RL windows each
    window's first step counted from its episode's (segment's) first window (None for ETH/UCY)."""

    ids: np.ndarray
    returns: np.ndarray
    manifest: Manifest
    column: str
    episode_offsets: np.ndarray | None


def read_window_returns(windows: Path) -> WindowReturns:
    """Read the returns (and, for D4RL windows, the episode offsets) from one pass over index.parquet."""
    windows = Path(windows)
    manifest = read_manifest(windows, tuple(RETURN_SOURCES))
    column, split = RETURN_SOURCES[manifest.kind]
    d4rl = manifest.kind == "windows"
    required = ("window_id", column) + (("split",) if split else ()) + (("segment", "start") if d4rl else ())
    table = read_table(windows / INDEX_FILE, required=required)
    ids = table.column("window_id").to_numpy()
    returns = table.column(column).to_numpy().astype(np.float64)
    if split is not None:
        keep = np.asarray(table.column("split").to_pylist()) == split
        ids, returns = ids[keep], returns[keep]
    if ids.size == 0:
        raise DataError(f"{windows / INDEX_FILE}: no windows to weight" + (f" in split {split!r}" if split else ""))
    offsets = _episode_offsets(table.column("segment").to_numpy(), table.column("start").to_numpy()) if d4rl else None
    return WindowReturns(ids.astype(np.int64), returns, manifest, column, offsets)


def _episode_offsets(segment: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Each window's start minus the start of its segment's first window (windows listed segment by segment)."""
    first = np.r_[True, segment[1:] != segment[:-1]]
    return start - np.maximum.accumulate(np.where(first, start, 0))


def weight_by_episode_offset(weights: np.ndarray, offsets: np.ndarray) -> dict[str, float]:
    """Mean weight of the windows whose first step is in each of EPISODE_STEP_BINS (empty bins left out)."""
    means = {}
    for name, (low, high) in EPISODE_STEP_BINS.items():
        keep = (offsets >= low) & (offsets < high if high is not None else True)
        if keep.any():
            means[name] = float(weights[keep].mean())
    return means


def write_weights(windows: Path, out: Path, config: WeightConfig, seed: int = 0) -> Path:
    """Compute the weights of `windows` under `config` and write the weights artifact `out`."""
    source = read_window_returns(windows)
    ids, returns, column, offsets = source.ids, source.returns, source.column, source.episode_offsets
    result = compute_weights(returns, config)
    with atomic_directory(Path(out), WEIGHTS_KIND, [windows]) as tmp:
        write_table(tmp / WEIGHTS_FILE, {"window_id": ids, "weight": result.weights, "return": returns})
        plot_histogram(tmp / HISTOGRAM_FILE, result.weights, returns, config, column, offsets)
        record = asdict(config) | {
            "clip": list(config.clip) if config.clip is not None else None,
            "windows_kind": source.manifest.kind,
            "return_column": column,
            "num_windows": int(ids.size),
            "median": result.median,
            "scale": result.scale,
            "spread": result.spread,
            "seed": seed,  # recorded only: the weights are a deterministic function of the returns
            "summary": summarize_weights(result.weights, config.clip),
        }
        if offsets is not None:
            record["weight_by_episode_step"] = weight_by_episode_offset(result.weights, offsets)
        write_manifest(tmp, Manifest(WEIGHTS_KIND, WEIGHTS_SCHEMA_VERSION, "weights", record, [input_record(windows)]))
    return Path(out)


def read_weights(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, Manifest]:
    """(window ids, weights, returns, manifest) of a weights artifact."""
    path = Path(path)
    manifest = read_manifest(path, WEIGHTS_KIND)
    check_schema(path, manifest, WEIGHTS_SCHEMA_VERSION)
    table = read_table(path / WEIGHTS_FILE, required=("window_id", "weight", "return"))
    columns = [table.column(name).to_numpy() for name in ("window_id", "weight", "return")]
    return columns[0], columns[1], columns[2], manifest


def plot_histogram(
    path: Path,
    weights: np.ndarray,
    returns: np.ndarray,
    config: WeightConfig,
    column: str,
    offsets: np.ndarray | None = None,
) -> None:
    """The returns and the weights as histograms, and, given episode offsets, the mean weight by step in the
    episode (matplotlib Agg, no timestamps)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    panels = 2 if offsets is None else 3
    figure = Figure(figsize=(4 * panels, 3.2), dpi=100)
    axes = figure.subplots(1, panels)
    axes[0].hist(returns, bins=50, color="tab:gray")
    axes[0].set(title=f"returns ({column})", xlabel="return", ylabel="windows")
    axes[1].hist(weights, bins=50, color="tab:blue")
    clip = f", clip {config.clip[0]:g}..{config.clip[1]:g}" if config.clip else ""
    beta = f", beta {config.beta:g}" if config.scheme == "exp" else ""
    axes[1].set(title=f"weights ({config.scheme}{beta}{clip})", xlabel="weight")
    if offsets is not None:
        sums = np.bincount(offsets, weights=weights)
        counts = np.bincount(offsets)
        steps = np.flatnonzero(counts)
        axes[2].plot(steps, sums[steps] / counts[steps], color="tab:blue", linewidth=1)
        axes[2].axhline(float(weights.mean()), color="tab:gray", linestyle="--", linewidth=1, label="all windows")
        axes[2].set(title="mean weight by step in the episode", xlabel="window's first step", ylabel="weight")
        axes[2].legend(loc="lower right")
    figure.tight_layout()
    figure.savefig(path, format="png", metadata={"Software": None})
