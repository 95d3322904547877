"""`imlectl data prepare ...`: raw artifacts -> training windows."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console

app = typer.Typer(help="Turn raw trajectories into training windows.", no_args_is_help=True)


@app.command("d4rl")
def prepare_d4rl(
    raw: Annotated[Path, typer.Option("--in", help="Raw trajectories artifact (generate, download or import).")],
    horizon: Annotated[int, typer.Option("--horizon", help="Window length H in steps.")],
    out: Annotated[Path, typer.Option("--out", help="Windows artifact folder to write.")],
    stride: Annotated[int, typer.Option("--stride", help="Steps between window starts.")] = 1,
) -> None:
    """Goal-conditioned windows (start and goal as the condition), normaliser statistics, Parquet index."""
    from imlectl.artifacts import read_manifest
    from imlectl.datasets.windows import prepare_d4rl_windows

    prepare_d4rl_windows(raw, out, horizon, stride)
    config = read_manifest(out).config
    console.print(
        f"[green]prepared[/green] {config['num_windows']:,} windows of {horizon} steps from "
        f"{config['num_segments']} segment(s) of {config['env']} -> {out}"
    )
