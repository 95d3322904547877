"""`imlectl data inspect PATH`: a rich summary of any artifact (manifest, files, shapes, kind-specific stats)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from imlectl.cli.console import console


def inspect(path: Annotated[Path, typer.Argument(help="An artifact folder.")]) -> None:
    """Kind, manifest, files with shapes; for ETH/UCY windows and weights also their statistics."""
    from imlectl.artifacts import read_manifest

    manifest = read_manifest(path)
    console.print(
        f"[bold]{path}[/bold]: kind [cyan]{manifest.kind}[/cyan], schema {manifest.schema_version}, "
        f"written by `imlectl {manifest.stage}` (imlectl {manifest.package_version})"
    )
    for record in manifest.inputs:
        console.print(f"  input {record['path']} (sha256 {record['sha256'][:12]}…)", markup=False)
    console.print(_files_table(path, manifest.files))
    console.print(_mapping_table("config", {k: v for k, v in manifest.config.items() if k != "summary"}))
    if manifest.kind == "eth-ucy-windows":
        _eth_ucy_windows(path)
    elif manifest.kind == "weights":
        _weights(path)
    elif manifest.kind == "windows":
        _returns(path)
        if str(manifest.config.get("env", "")).startswith("maze2d"):
            _maze2d_start_cells(path)


def _files_table(folder: Path, files: dict[str, str]) -> Table:
    from imlectl.artifacts import read_table

    table = Table("file", "size", "dataset / columns", "shape", "dtype", title="files")
    for name in sorted(files):
        file = folder / name
        size = f"{file.stat().st_size / 1e6:.2f} MB"
        if name.endswith((".hdf5", ".h5")):
            table.add_row(name, size, "", "", "")
            for key, shape, dtype in _hdf5_datasets(file):
                table.add_row("", "", key, shape, dtype)
        elif name.endswith(".parquet"):
            parquet = read_table(file)
            table.add_row(name, size, ", ".join(parquet.column_names), f"{parquet.num_rows:,} rows", "")
        else:
            table.add_row(name, size, "", "", "")
    return table


def _hdf5_datasets(file: Path) -> list[tuple[str, str, str]]:
    """(name, shape, dtype) of every dataset in an HDF5 file."""
    import h5py

    from imlectl.errors import ArtifactError

    rows: list[tuple[str, str, str]] = []

    def visit(key: str, obj: object) -> None:
        if isinstance(obj, h5py.Dataset):
            rows.append((key, str(obj.shape), str(obj.dtype)))

    try:
        with h5py.File(file, "r") as handle:
            handle.visititems(visit)
    except OSError as exc:
        raise ArtifactError(f"{file}: not a readable HDF5 file ({exc})") from None
    return rows


def _mapping_table(title: str, values: dict[str, Any]) -> Table:
    table = Table("key", "value", title=title)
    for key in sorted(values):
        value = values[key]
        text = ", ".join(f"{k}: {v}" for k, v in value.items()) if isinstance(value, dict) else str(value)
        table.add_row(key, text if len(text) < 160 else text[:157] + "...")
    return table


def _stats_table(title: str, rows: dict[str, dict[str, float]]) -> Table:
    keys = ("count", "mean", "min", "p05", "p25", "median", "p75", "p95", "max")
    table = Table("", *keys, title=title)
    for name, stats in rows.items():
        table.add_row(name, *(f"{stats[k]:,.0f}" if k == "count" else f"{stats[k]:.3g}" for k in keys))
    return table


def _eth_ucy_windows(path: Path) -> None:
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
        console.print(_stats_table(f"labels, {split} split (clearances over windows with a neighbour)", labels))


def _weights(path: Path) -> None:
    from imlectl.control.reward_weights import summarize_weights
    from imlectl.control.weights_artifact import EPISODE_STEP_BINS, read_weights

    _, weights, returns, manifest = read_weights(path)
    clip = manifest.config.get("clip")
    stats = summarize_weights(weights, tuple(clip) if clip else None)
    console.print(_stats_table("weight distribution", {"weight": stats, "return": summarize_weights(returns)}))
    if clip:
        low, high = stats["share_at_low"], stats["share_at_high"]
        console.print(f"at the clip bounds: {low:.1%} at {clip[0]:g}, {high:.1%} at {clip[1]:g}")
    by_step = manifest.config.get("weight_by_episode_step")
    if by_step:
        cells = ", ".join(f"{steps}: {by_step[steps]:.3g}" for steps in EPISODE_STEP_BINS if steps in by_step)
        console.print(f"mean weight by the window's first step in its episode: {cells} (all: {stats['mean']:.3g})")


def _returns(path: Path) -> None:
    from imlectl.artifacts import read_table
    from imlectl.control.reward_weights import summarize_weights

    table = read_table(path / "index.parquet", required=("return_to_go",))
    returns = table.column("return_to_go").to_numpy()
    console.print(_stats_table("windows", {"return_to_go": summarize_weights(returns)}))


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
