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
    normalizer: Annotated[
        str | None, typer.Option("--normalizer", help="limits or gaussian (default: gaussian for locomotion).")
    ] = None,
    padding: Annotated[
        bool | None,
        typer.Option(
            "--padding/--no-padding",
            help="Windows of a terminated episode run past its end into zero rows (default: on for locomotion).",
        ),
    ] = None,
    split_at_goal_exit: Annotated[
        bool | None,
        typer.Option(
            "--split-at-goal-exit/--no-split-at-goal-exit",
            help="Maze2D: end a segment where the ball leaves the goal (default: on for Maze2D).",
        ),
    ] = None,
    termination_penalty: Annotated[
        float | None,
        typer.Option(
            "--termination-penalty", help="Added to a terminated episode's last reward (default: -100 locomotion)."
        ),
    ] = None,
) -> None:
    """Training windows, normaliser statistics and a Parquet index; the defaults are the paper's code's per
    domain (Maze2D: start and goal condition, limits normaliser, split at goal exits; locomotion: start
    condition, Gaussian normaliser, padded windows, termination penalty -100)."""
    from dataclasses import replace

    from imlectl.artifacts import read_manifest
    from imlectl.datasets.d4rl.schema import TRAJECTORIES_KIND
    from imlectl.datasets.windows import WindowOptions, prepare_d4rl_windows

    env = str(read_manifest(raw, TRAJECTORIES_KIND).config.get("env", "unknown"))
    chosen = {
        "normalizer": normalizer,
        "padding": padding,
        "split_at_goal_exit": split_at_goal_exit,
        "termination_penalty": termination_penalty,
    }
    options = replace(WindowOptions.for_env(env), **{k: v for k, v in chosen.items() if v is not None})
    prepare_d4rl_windows(raw, out, horizon, stride, options)
    config = read_manifest(out).config
    console.print(
        f"[green]prepared[/green] {config['num_windows']:,} windows of {horizon} steps from "
        f"{config['num_segments']} segment(s) of {config['env']} -> {out}"
    )
