"""The `weights` artifact: per-window loss weights computed from a windows artifact's returns.

Layout: `weights.parquet` (window_id, weight, return), `histogram.png`, `manifest.json` (the weight config,
the return column used, the median and scale). `imlectl train --weights DIR` reads `weights.parquet`.

Which return: D4RL windows (kind `windows`) carry the discounted return-to-go (`return_to_go`, discount
0.99); ETH/UCY navigation windows (kind `eth-ucy-windows`) carry the CBF safety return (`safety_return`),
and only their train split is weighted (the test split is the evaluation set and is never trained on).
The kinds are named here as strings: control sits below datasets and does not import them.
"""

from __future__ import annotations

from dataclasses import asdict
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
from imlectl.control.reward_weights import WeightConfig, compute_weights, summarize_weights
from imlectl.errors import DataError

WEIGHTS_KIND: Final[str] = "weights"
WEIGHTS_SCHEMA_VERSION: Final[int] = 1
WEIGHTS_FILE: Final[str] = "weights.parquet"
HISTOGRAM_FILE: Final[str] = "histogram.png"
INDEX_FILE: Final[str] = "index.parquet"
# windows kind -> (return column of its index.parquet, split to weight or None for all rows)
RETURN_SOURCES: Final[dict[str, tuple[str, str | None]]] = {
    "windows": ("return_to_go", None),
    "eth-ucy-windows": ("safety_return", "train"),
}


def read_window_returns(windows: Path) -> tuple[np.ndarray, np.ndarray, Manifest, str]:
    """(window ids, returns, manifest, return column) of the windows to weight."""
    windows = Path(windows)
    manifest = read_manifest(windows, tuple(RETURN_SOURCES))
    column, split = RETURN_SOURCES[manifest.kind]
    required = ("window_id", column) + (("split",) if split else ())
    table = read_table(windows / INDEX_FILE, required=required)
    ids = table.column("window_id").to_numpy()
    returns = table.column(column).to_numpy().astype(np.float64)
    if split is not None:
        keep = np.asarray(table.column("split").to_pylist()) == split
        ids, returns = ids[keep], returns[keep]
    if ids.size == 0:
        raise DataError(f"{windows / INDEX_FILE}: no windows to weight" + (f" in split {split!r}" if split else ""))
    return ids.astype(np.int64), returns, manifest, column


def write_weights(windows: Path, out: Path, config: WeightConfig, seed: int = 0) -> Path:
    """Compute the weights of `windows` under `config` and write the weights artifact `out`."""
    ids, returns, source, column = read_window_returns(windows)
    result = compute_weights(returns, config)
    with atomic_directory(Path(out)) as tmp:
        write_table(tmp / WEIGHTS_FILE, {"window_id": ids, "weight": result.weights, "return": returns})
        plot_histogram(tmp / HISTOGRAM_FILE, result.weights, returns, config, column)
        record = asdict(config) | {
            "clip": list(config.clip) if config.clip is not None else None,
            "windows_kind": source.kind,
            "return_column": column,
            "num_windows": int(ids.size),
            "median": result.median,
            "scale": result.scale,
            "spread": result.spread,
            "seed": seed,  # recorded only: the weights are a deterministic function of the returns
            "summary": summarize_weights(result.weights, config.clip),
        }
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


def plot_histogram(path: Path, weights: np.ndarray, returns: np.ndarray, config: WeightConfig, column: str) -> None:
    """Two panels: the returns and the weights, as histograms (matplotlib Agg, no timestamps)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 3.2), dpi=100)
    left, right = figure.subplots(1, 2)
    left.hist(returns, bins=50, color="tab:gray")
    left.set(title=f"returns ({column})", xlabel="return", ylabel="windows")
    right.hist(weights, bins=50, color="tab:blue")
    clip = f", clip {config.clip[0]:g}..{config.clip[1]:g}" if config.clip else ""
    beta = f", beta {config.beta:g}" if config.scheme == "exp" else ""
    right.set(title=f"weights ({config.scheme}{beta}{clip})", xlabel="weight")
    figure.tight_layout()
    figure.savefig(path, format="png", metadata={"Software": None})
