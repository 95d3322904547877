"""`imlectl eval`: evaluate a planner on a task."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import Seed, Threads, configure_compute, slow_bf16_warnings


def evaluate(
    planner: Annotated[
        str,
        typer.Option(
            "--planner",
            help="Maze2D: imle, imle-onnx, diffuser, cfm. "
            "ucy: straight, mppi, imle, imle-mppi, cobl, cobl-mppi, cfm-nav, cfm-mppi. "
            "hopper, walker2d, halfcheetah: imle, diffuser.",
        ),
    ],
    task: Annotated[
        str,
        typer.Option("--task", help="maze2d-umaze, maze2d-medium, maze2d-large, ucy, hopper, walker2d or halfcheetah."),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Evaluation artifact folder to write (kind maze2d-evaluation, locomotion-evaluation or "
            "navigation-evaluation, by task).",
        ),
    ],
    checkpoint: Annotated[
        Path | None, typer.Option("--checkpoint", help="Run folder from `imlectl train` (or an .onnx file).")
    ] = None,
    episodes: Annotated[int, typer.Option("--episodes", help="Maze2D, locomotion: number of episodes.")] = 50,
    value: Annotated[
        Path | None, typer.Option("--value", help="Locomotion: the value run (`imlectl train --model value`).")
    ] = None,
    max_steps: Annotated[
        int, typer.Option("--max-steps", help="Locomotion: env steps per episode (D4RL: 1000).")
    ] = 1000,
    multi_task: Annotated[bool, typer.Option("--multi-task", help="Maze2D: a random target per episode.")] = False,
    candidates: Annotated[
        int | None,
        typer.Option(
            "--candidates", "--batch", help="K: candidate trajectories per plan (the planner's samples; --batch: ucy)."
        ),
    ] = None,
    data: Annotated[Path | None, typer.Option("--data", help="ucy: eth-ucy-windows artifact.")] = None,
    scenes: Annotated[int, typer.Option("--scenes", help="ucy: scenes of the seeded evaluation set.")] = 500,
    radius: Annotated[float, typer.Option("--radius", help="ucy: safety radius of the planning cost (m).")] = 0.5,
    protocol: Annotated[
        str | None,
        typer.Option(
            "--protocol",
            help="ucy: replan (a plan per data step toward the fixed goal, its first control executed, as the "
            "CFM-MPPI evaluation does; the default) or open-loop (one plan per scene, executed in full). "
            "--closed-loop runs its own loop.",
            show_default=False,
        ),
    ] = None,
    closed_loop: Annotated[
        bool, typer.Option("--closed-loop", help="ucy: replan at --rate on replayed scenes.")
    ] = False,
    rate: Annotated[float | None, typer.Option("--rate", help="ucy: closed-loop replanning rate (Hz).")] = None,
    dtype: Annotated[
        str, typer.Option("--dtype", help="Network precision: fp32, bf16, or mixed (bf16 wide layers; time-major).")
    ] = "fp32",
    graph: Annotated[
        str, typer.Option("--graph", help="imle, imle-mppi: the network as frozen, eager or compiled graph.")
    ] = "frozen",
    layout: Annotated[
        str, typer.Option("--layout", help="Network memory layout: channels-first, channels-last or time-major.")
    ] = "channels-first",
    device: Annotated[
        str, typer.Option("--device", help="Where the network runs: cpu, or cuda (imle and imle-mppi planners).")
    ] = "cpu",
    cost: Annotated[
        list[str] | None,
        typer.Option("--cost", help="ucy: a cost weight, e.g. --cost clearance_weight=50 (repeatable)."),
    ] = None,
    mppi: Annotated[
        list[str] | None,
        typer.Option(
            "--mppi",
            help="ucy, planners that refine with MPPI: a setting, e.g. --mppi noise_knots=0 (repeatable; "
            "num_samples, temperature, noise_sigma, noise_knots, iterations, max_action_norm, and for imle-mppi, "
            "cobl-mppi, cfm-mppi proposals=per-proposal|joint|best).",
        ),
    ] = None,
    pedestrians: Annotated[
        str,
        typer.Option(
            "--pedestrians",
            help="ucy: present (every pedestrian present at the start, while recorded) or full-track (only "
            "those recorded at every step, as the CFM-MPPI evaluation keeps them).",
        ),
    ] = "present",
    observe: Annotated[
        str,
        typer.Option(
            "--observe",
            help="ucy: current (a plan at data step t sees the pedestrians at t) or next (at t + 1, the CFM-MPPI "
            "evaluation's indexing).",
        ),
    ] = "current",
    start: Annotated[
        str,
        typer.Option(
            "--start", help="ucy: recorded (the ego's recorded velocity and history) or rest (at rest, as CFM-MPPI)."
        ),
    ] = "recorded",
    workers: Annotated[
        int,
        typer.Option(
            "--workers",
            help="Processes to split the episodes or scenes over, the results the same as with 1 at the same "
            "--threads (per process; 0: the cores split between them). Not with --closed-loop.",
        ),
    ] = 1,
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Run the task's protocol: Maze2D (also by start cell) or locomotion normalised scores (mean ± s.e.) or UCY
    navigation metrics."""
    from imlectl.errors import ConfigError
    from imlectl.evaluation import run
    from imlectl.models.runtime import Runtime

    configure_compute(threads)
    _share_cores(threads, workers)
    runtime = Runtime(dtype, graph, layout, device)  # validated once, for every task
    warnings = slow_bf16_warnings(dtype) if device == "cpu" else []
    if task == run.NAVIGATION_TASK:
        if data is None:
            raise ConfigError(
                "--task ucy needs --data (an eth-ucy-windows artifact from `imlectl data prepare eth-ucy`)"
            )
        protocol = protocol or ("open-loop" if closed_loop else "replan")  # the closed loop runs its own loop
        with progress_bar(f"evaluating {planner} on {task}", scenes, warnings) as advance:
            summary = run.evaluate_ucy(
                planner=planner, checkpoint=checkpoint, data=data, scenes=scenes, radius=radius, seed=seed, out=out,
                protocol=protocol, closed_loop=closed_loop, rate_hz=rate, batch=candidates, runtime=runtime, cost=cost,
                mppi=mppi, pedestrians=pedestrians, observe=observe,
                start=start, progress=advance, workers=workers,
            )  # fmt: skip
        console.print(f"[green]{task}[/green] {planner}: " + _navigation_line(summary) + f" -> {out}")
        return
    flags = {
        "--cost": bool(cost),
        "--mppi": bool(mppi),
        "--pedestrians": pedestrians != "present",
        "--protocol": protocol is not None,
        "--observe": observe != "current",
        "--start": start != "recorded",
    }
    flag = next((name for name, given in flags.items() if given), None)
    if flag is not None:
        raise ConfigError(f"{flag} is a navigation setting; --task {task} has no scenes (use --task ucy)")
    if checkpoint is None:
        raise ConfigError(f"--task {task} needs --checkpoint")
    if task in run.LOCOMOTION_TASKS:
        if value is None:
            raise ConfigError(f"--task {task} needs --value (a run from `imlectl train --model value`)")
        with progress_bar(f"evaluating {planner} on {task}", episodes * max_steps, warnings) as advance:
            summary = run.evaluate_locomotion_task(
                task=task, planner=planner, checkpoint=checkpoint, value=value, episodes=episodes, seed=seed, out=out,
                max_steps=max_steps, num_candidates=candidates, runtime=runtime, progress=advance, workers=workers,
            )  # fmt: skip
        _print_scores(task, planner, summary, out)
        return
    with progress_bar(f"evaluating {planner} on {task}", episodes, warnings) as advance:
        summary = run.evaluate(
            task=task, planner=planner, checkpoint=checkpoint, episodes=episodes, seed=seed, out=out,
            multi_task=multi_task, num_candidates=candidates, runtime=runtime, progress=advance, workers=workers,
        )  # fmt: skip
    _print_scores(task, planner, summary, out)
    console.print(_start_cell_table(out))


def _share_cores(threads: int, workers: int) -> None:
    """--threads is per process; left at 0 with several workers, each gets max(1, torch's default // workers)."""
    if threads == 0 and workers > 1:
        import torch

        torch.set_num_threads(max(1, torch.get_num_threads() // workers))


def _print_scores(task: str, planner: str, summary: dict, out: Path) -> None:
    console.print(
        f"[green]{task}[/green] {planner}: score {summary['score_mean']:.1f} ± {summary['score_se']:.1f} "
        f"over {summary['episodes']} episodes; plan latency median {summary['latency_median_ms']:.2f} ms, "
        f"p95 {summary['latency_p95_ms']:.2f} ms -> {out}"
    )


def _start_cell_table(out: Path) -> Table:
    """The Maze2D evaluation's score by start cell, as written to its start_cells.parquet."""
    from imlectl.artifacts import read_table
    from imlectl.evaluation.results import START_CELL_COLUMNS, START_CELLS_FILE

    cells = read_table(out / START_CELLS_FILE, required=START_CELL_COLUMNS).to_pylist()
    table = Table("start cell (row, col)", "episodes", "score (± s.e.)", "return", "return 0", title="by start cell")
    for row in cells:
        table.add_row(
            f"({row['start_row']}, {row['start_col']})",
            str(row["episodes"]),
            f"{row['score_mean']:.1f} ± {row['score_se']:.1f}",
            f"{row['return_mean']:.1f}",
            str(row["zero_return"]),
        )
    return table


def _navigation_line(summary: dict) -> str:
    line = (
        f"collision {summary['collision_rate_0p5m']:.1%} (0.5 m) / {summary['collision_rate_0p7m']:.1%} (0.7 m), "
        f"goal error {summary['goal_error_m']:.3f} m, jerk {summary['jerk_mps3']:.3f} m/s^3, "
        f"{summary['plans_per_s']:.1f} plans/s, latency p50 {summary['latency_median_ms']:.2f} ms "
        f"p99 {summary['latency_p99_ms']:.2f} ms"
    )
    if summary.get("protocol") == "replan":
        line += ", replanned at every data step"
    if summary["closed_loop"]:
        line += f", achieved {summary['achieved_rate_hz']:.1f} Hz, {summary['deadline_misses']} deadline misses"
    return line


def register(app: typer.Typer) -> None:
    app.command("eval")(evaluate)
