"""`imlectl data generate ...`: make datasets with a simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from imlectl.cli.console import console, progress_bar

app = typer.Typer(help="Generate datasets with a simulator, as their authors did.", no_args_is_help=True)


@app.callback()
def _group() -> None:
    """Generate datasets with a simulator, as their authors did."""


@app.command("maze2d")
def maze2d(
    out: Annotated[Path, typer.Option(help="Artifact folder to write (replaced atomically).")],
    maze: Annotated[Literal["umaze", "medium", "large"], typer.Option(help="D4RL layout.")] = "umaze",
    steps: Annotated[int | None, typer.Option(min=1, help="Steps (default: D4RL's 1M / 2M / 4M).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the single random generator.")] = 0,
) -> None:
    """Roll out D4RL's noisy waypoint controller in Maze2D (maze2d-*-v1) and write the dataset."""
    from imlectl.artifacts import read_arrays
    from imlectl.datasets.d4rl.schema import RAW_FILE
    from imlectl.datasets.maze2d import write_maze2d_dataset
    from imlectl.envs.maze2d import DATASET_STEPS

    total = DATASET_STEPS[maze] if steps is None else steps
    with progress_bar(f"generating maze2d-{maze}", total) as advance:
        path = write_maze2d_dataset(out, maze, steps, seed, progress=advance)
    arrays = read_arrays(path / RAW_FILE, ["rewards", "timeouts"])
    console.print(
        f"[green]maze2d-{maze}[/green]: {total:,} steps, {int(arrays['timeouts'].sum()) + 1:,} targets, "
        f"{arrays['rewards'].mean():.1%} rewarded steps -> {path}"
    )
