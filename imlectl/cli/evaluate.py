"""`imlectl eval`: evaluate a planner on a task."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import Seed, Threads, set_threads


def evaluate(
    planner: Annotated[str, typer.Option("--planner", help="Planner: imle, imle-onnx, diffuser or cfm.")],
    task: Annotated[str, typer.Option("--task", help="Task: maze2d-umaze, maze2d-medium or maze2d-large.")],
    checkpoint: Annotated[Path, typer.Option("--checkpoint", help="Run folder from `imlectl train`.")],
    out: Annotated[Path, typer.Option("--out", help="Evaluation artifact folder to write.")],
    episodes: Annotated[int, typer.Option("--episodes", help="Number of episodes.")] = 50,
    multi_task: Annotated[bool, typer.Option("--multi-task", help="A random target per episode.")] = False,
    candidates: Annotated[int | None, typer.Option("--candidates", help="Candidates per plan.")] = None,
    dtype: Annotated[str, typer.Option("--dtype", help="Network precision: fp32 or bf16.")] = "fp32",
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Run the task's evaluation protocol: returns, normalised scores (mean and standard error), latency."""
    from imlectl.evaluation.run import evaluate as run_evaluation

    set_threads(threads)
    with progress_bar(f"evaluating {planner} on {task}", episodes) as advance:
        summary = run_evaluation(
            task=task,
            planner=planner,
            checkpoint=checkpoint,
            episodes=episodes,
            seed=seed,
            out=out,
            multi_task=multi_task,
            num_candidates=candidates,
            dtype=dtype,
            progress=advance,
        )
    console.print(
        f"[green]{task}[/green] {planner}: score {summary['score_mean']:.1f} ± {summary['score_se']:.1f} "
        f"over {summary['episodes']} episodes; plan latency median {summary['latency_median_ms']:.2f} ms, "
        f"p95 {summary['latency_p95_ms']:.2f} ms -> {out}"
    )


def register(app: typer.Typer) -> None:
    app.command("eval")(evaluate)
