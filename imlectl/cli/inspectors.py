"""What `imlectl data inspect` adds per kind: the inspectors named by the artifact kinds' records.

Each takes the artifact folder and its manifest and prints with the CLI's console
(imlectl/artifacts/registry.py names them as "imlectl.cli.inspectors:NAME").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.table import Table

from imlectl.artifacts.manifest import Manifest
from imlectl.cli.console import console


def mapping_table(title: str, values: dict[str, Any]) -> Table:
    """A key / value table of `values`, sorted by key; a dict value on one line, a long one cut at 160 characters."""
    table = Table("key", "value", title=title)
    for key in sorted(values):
        value = values[key]
        text = ", ".join(f"{k}: {v}" for k, v in value.items()) if isinstance(value, dict) else str(value)
        table.add_row(key, text if len(text) < 160 else text[:157] + "...")
    return table


def stats_table(title: str, rows: dict[str, dict[str, float]]) -> Table:
    """A table of distribution statistics (`summarize_weights`' keys), one row per name."""
    keys = ("count", "mean", "min", "p05", "p25", "median", "p75", "p95", "max")
    table = Table("", *keys, title=title)
    for name, stats in rows.items():
        table.add_row(name, *(f"{stats[k]:,.0f}" if k == "count" else f"{stats[k]:.3g}" for k in keys))
    return table


def eth_ucy_windows(path: Path, manifest: Manifest) -> None:
    """Windows per scene, ground-truth clearance and label statistics of an `eth-ucy-windows` artifact."""
    from imlectl.datasets.eth_ucy.summary import summarize_eth_ucy_windows

    summary = summarize_eth_ucy_windows(path)
    scenes = Table("split", "scene set", "scene", "windows", "original", title="windows per scene")
    for row in summary["per_scene"]:
        scenes.add_row(row["split"], row["scene_set"], row["scene"], f"{row['windows']:,}", f"{row['original']:,}")
    console.print(scenes)
    first = next(iter(summary["groups"].values()))
    radius = summary["safety_radius_m"]
    groups = Table("windows", "count", f"clear at {radius:g} m", *list(first)[2:], title="clearance (ground truth)")
    for name, values in summary["groups"].items():
        cells = [f"{v:.1%}" for k, v in values.items() if k not in ("windows", "clear")]
        groups.add_row(name, f"{values['windows']:,}", f"{values['clear']:.1%}", *cells)
    console.print(groups)
    for split, labels in summary["labels"].items():
        console.print(stats_table(f"labels, {split} split (clearances over windows with a neighbour)", labels))


def weights(path: Path, manifest: Manifest) -> None:
    """The weight and return distributions of a `weights` artifact."""
    from imlectl.control.reward_weights import summarize_weights
    from imlectl.control.weights_artifact import EPISODE_STEP_BINS, read_weights

    _, values, returns, _ = read_weights(path)
    clip = manifest.config.get("clip")
    stats = summarize_weights(values, tuple(clip) if clip else None)
    console.print(stats_table("weight distribution", {"weight": stats, "return": summarize_weights(returns)}))
    if clip:
        low, high = stats["share_at_low"], stats["share_at_high"]
        console.print(f"at the clip bounds: {low:.1%} at {clip[0]:g}, {high:.1%} at {clip[1]:g}")
    by_step = manifest.config.get("weight_by_episode_step")
    if by_step:
        cells = ", ".join(f"{steps}: {by_step[steps]:.3g}" for steps in EPISODE_STEP_BINS if steps in by_step)
        console.print(f"mean weight by the window's first step in its episode: {cells} (all: {stats['mean']:.3g})")


def windows(path: Path, manifest: Manifest) -> None:
    """The return-to-go distribution of a `windows` artifact; for Maze2D also the windows by start cell."""
    _returns(path)
    if str(manifest.config.get("env", "")).startswith("maze2d"):
        _maze2d_start_cells(path)


def evaluation_summary(path: Path, manifest: Manifest) -> None:
    """The summary row of an evaluation artifact (any of the three evaluation kinds)."""
    console.print(mapping_table("summary", manifest.config.get("summary", {})))


def _returns(path: Path) -> None:
    from imlectl.artifacts import read_table
    from imlectl.control.reward_weights import summarize_weights

    table = read_table(path / "index.parquet", required=("return_to_go",))
    returns = table.column("return_to_go").to_numpy()
    console.print(stats_table("windows", {"return_to_go": summarize_weights(returns)}))


def _maze2d_start_cells(path: Path) -> None:
    from imlectl.datasets.maze2d.window_cells import windows_by_start_cell
    from imlectl.datasets.windows import load_windows

    windows = load_windows(path)
    table = Table("cell (row, col)", "windows", "reach the goal", "end in the goal cell", title="windows by start cell")
    for row in windows_by_start_cell(windows):
        table.add_row(
            f"({row['row']}, {row['col']})",
            f"{row['windows']:,}",
            f"{row['reach_goal']:.1%}",
            f"{row['end_in_goal_cell']:.1%}",
        )
    console.print(table)
    console.print(
        f"reach the goal: the ball comes within 0.5 of the evaluation goal within the window's {windows.horizon} steps"
    )
