"""`imlectl data generate ...`: make datasets with a simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import check_seed

app = typer.Typer(help="Generate datasets with a simulator, as their authors did.", no_args_is_help=True)


@app.callback()
def _group() -> None:
    """Generate datasets with a simulator, as their authors did."""


@app.command("maze2d")
def maze2d(
    out: Annotated[Path, typer.Option(help="Artifact folder to write (replaced atomically).")],
    maze: Annotated[Literal["umaze", "medium", "large"], typer.Option(help="D4RL layout.")] = "umaze",
    steps: Annotated[int | None, typer.Option(min=1, help="Steps (default: D4RL's 1M / 2M / 4M).")] = None,
    seed: Annotated[int, typer.Option(callback=check_seed, help="Seed of the single random generator.")] = 0,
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


@app.command("loco")
def loco(
    out: Annotated[Path, typer.Option(help="Artifact folder to write (replaced atomically).")],
    env: Annotated[str, typer.Option(help="hopper, walker2d or halfcheetah (gymnasium <Env>-v4).")],
    policy: Annotated[
        str, typer.Option(help="expert (TQC), medium (SAC), medium-expert (both, D4RL's) or a policies .npz file.")
    ] = "expert",
    steps: Annotated[
        int, typer.Option(help="Steps (per policy for medium-expert), in as many 1000-step episodes as needed.")
    ] = 1_000_000,
    seed: Annotated[int, typer.Option(callback=check_seed, help="Seed of the single random generator.")] = 0,
    policies: Annotated[
        Path | None, typer.Option(help="Folder of the expert/medium policies [$IMLECTL_DATA or data/, policies].")
    ] = None,
) -> None:
    """Roll out a behaviour policy's stochastic actions in MuJoCo and write a D4RL-style locomotion dataset."""
    from imlectl.artifacts import read_arrays, read_manifest
    from imlectl.datasets.d4rl.schema import RAW_FILE
    from imlectl.datasets.loco import default_policies_dir, episode_returns, normalized_score, write_loco_dataset
    from imlectl.datasets.loco.generate import MIXES

    with progress_bar(f"generating {env}", steps * len(MIXES.get(policy, (policy,)))) as advance:
        path = write_loco_dataset(out, env, policy, policies or default_policies_dir(), steps, seed, advance)
    arrays = read_arrays(path / RAW_FILE, ["rewards", "terminals", "timeouts"])
    returns = episode_returns(arrays["rewards"], arrays["terminals"], arrays["timeouts"])
    episodes = len(returns) + int(not (arrays["terminals"][-1] or arrays["timeouts"][-1]))
    if len(returns):
        mean = float(returns.mean())
        summary = f"mean return {mean:,.1f} (D4RL score {normalized_score(env, mean):.1f})"
    else:
        summary = "no finished episode"
    name = read_manifest(path).config["env"]
    counts = f"{len(arrays['rewards']):,} steps, {episodes:,} episode(s) ({len(returns):,} finished)"
    console.print(f"[green]{name}[/green]: {counts}, {summary} -> {path}", soft_wrap=True)
