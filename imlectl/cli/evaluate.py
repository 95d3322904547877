"""`imlectl eval`: evaluate a planner on a task."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import FASTEST, Seed, Threads, configure_compute, runtime_note, slow_bf16_warnings

if TYPE_CHECKING:
    from imlectl.evaluation.summaries import EpisodeSummary, NavigationSummary

MAZE2D = "Maze2D"  # the help panels of `imlectl eval --help`, one per domain (imlectl/evaluation/options.py)
LOCOMOTION = "Locomotion (hopper, walker2d, halfcheetah)"
NAVIGATION = "Navigation (ucy)"
RUNTIME = "How the planner runs"


def evaluate(
    planner: Annotated[
        str,
        typer.Option(
            "--planner",
            help="Maze2D: imle, imle-onnx, diffuser, cfm. "
            "ucy: straight, mppi, imle, imle-mppi, cobl, cobl-mppi, cfm (alias cfm-nav), cfm-mppi, imle-onnx. "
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
    candidates: Annotated[
        int | None,
        typer.Option("--candidates", "--batch", help="K: candidate trajectories per plan (default: the checkpoint's)."),
    ] = None,
    episodes: Annotated[
        int | None,
        typer.Option("--episodes", help="Episodes.", show_default="50", rich_help_panel="Maze2D and locomotion"),
    ] = None,
    multi_task: Annotated[
        bool, typer.Option("--multi-task", help="A random target per episode.", rich_help_panel=MAZE2D)
    ] = False,
    value: Annotated[
        Path | None,
        typer.Option("--value", help="The value run (`imlectl train --model value`).", rich_help_panel=LOCOMOTION),
    ] = None,
    max_steps: Annotated[
        int | None,
        typer.Option(
            "--max-steps", help="Env steps per episode (D4RL: 1000).", show_default="1000", rich_help_panel=LOCOMOTION
        ),
    ] = None,
    calibration: Annotated[
        Path | None,
        typer.Option(
            "--calibration",
            help="--dtype int8: the --checkpoint's training windows (ucy: its eth-ucy-windows, the train split), "
            "256 drawn with --seed to calibrate on.",
            rich_help_panel=RUNTIME,
        ),
    ] = None,
    data: Annotated[
        Path | None, typer.Option("--data", help="eth-ucy-windows artifact.", rich_help_panel=NAVIGATION)
    ] = None,
    scenes: Annotated[
        int | None,
        typer.Option(
            "--scenes", help="Scenes of the seeded evaluation set.", show_default="500", rich_help_panel=NAVIGATION
        ),
    ] = None,
    radius: Annotated[
        float | None,
        typer.Option(
            "--radius", help="Safety radius of the planning cost (m).", show_default="0.5", rich_help_panel=NAVIGATION
        ),
    ] = None,
    protocol: Annotated[
        str | None,
        typer.Option(
            "--protocol",
            help="replan (a plan per data step toward the fixed goal, its first control executed, as the "
            "CFM-MPPI evaluation does; the default) or open-loop (one plan per scene, executed in full). "
            "--closed-loop runs its own loop.",
            show_default=False,
            rich_help_panel=NAVIGATION,
        ),
    ] = None,
    closed_loop: Annotated[
        bool, typer.Option("--closed-loop", help="Replan at --rate on replayed scenes.", rich_help_panel=NAVIGATION)
    ] = False,
    rate: Annotated[
        float | None, typer.Option("--rate", help="Closed-loop replanning rate (Hz).", rich_help_panel=NAVIGATION)
    ] = None,
    cost: Annotated[
        list[str] | None,
        typer.Option(
            "--cost",
            help="A cost weight, e.g. --cost clearance_weight=50 (repeatable).",
            rich_help_panel=NAVIGATION,
        ),
    ] = None,
    mppi: Annotated[
        list[str] | None,
        typer.Option(
            "--mppi",
            help="For planners that refine with MPPI: a setting, e.g. --mppi noise_knots=0 (repeatable; "
            "num_samples, temperature, noise_sigma, noise_knots, iterations, max_action_norm, and for imle-mppi, "
            "cobl-mppi, cfm-mppi proposals=per-proposal|joint|best).",
            rich_help_panel=NAVIGATION,
        ),
    ] = None,
    pedestrians: Annotated[
        str | None,
        typer.Option(
            "--pedestrians",
            help="present (every pedestrian present at the start, while recorded) or full-track (only "
            "those recorded at every step, as the CFM-MPPI evaluation keeps them).",
            show_default="present",
            rich_help_panel=NAVIGATION,
        ),
    ] = None,
    observe: Annotated[
        str | None,
        typer.Option(
            "--observe",
            help="current (a plan at data step t sees the pedestrians at t) or next (at t + 1, the CFM-MPPI "
            "evaluation's indexing).",
            show_default="current",
            rich_help_panel=NAVIGATION,
        ),
    ] = None,
    start: Annotated[
        str | None,
        typer.Option(
            "--start",
            help="recorded (the ego's recorded velocity and history) or rest (at rest, as CFM-MPPI).",
            show_default="recorded",
            rich_help_panel=NAVIGATION,
        ),
    ] = None,
    dtype: Annotated[
        str | None,
        typer.Option(
            "--dtype",
            help="Network precision: fp32, bf16, mixed (bf16 wide layers; time-major), or int8: locomotion imle's "
            "generator and value, or ucy imle / imle-mppi's generator, on ONNX Runtime's int8 graphs "
            "(--calibration). An `export onnx --quantize int8` "
            "file runs int8 as it is (--planner imle-onnx, Maze2D; --dtype left fp32).",
            show_default=FASTEST,
            rich_help_panel=RUNTIME,
        ),
    ] = None,
    graph: Annotated[
        str | None,
        typer.Option(
            "--graph",
            help="imle, imle-mppi: the network eager or compiled (torch.compile, needs a C++ compiler).",
            show_default=FASTEST,
            rich_help_panel=RUNTIME,
        ),
    ] = None,
    layout: Annotated[
        str | None,
        typer.Option(
            "--layout",
            help="Network memory layout: channels-first, channels-last or time-major.",
            show_default=FASTEST,
            rich_help_panel=RUNTIME,
        ),
    ] = None,
    device: Annotated[
        str,
        typer.Option(
            "--device",
            help="Where the network runs: cpu, or cuda (imle and imle-mppi planners).",
            rich_help_panel=RUNTIME,
        ),
    ] = "cpu",
    workers: Annotated[
        int,
        typer.Option(
            "--workers",
            help="Processes to split the episodes or scenes over, the results the same as with 1 at the same "
            "--threads (per process; 0: the cores split between them). Not with --closed-loop.",
            rich_help_panel=RUNTIME,
        ),
    ] = 1,
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Run the task's protocol: Maze2D (also by start cell) or locomotion normalised scores (mean ± s.e.) or UCY
    navigation metrics. Each domain takes its own options (grouped below); one of another domain is refused."""
    from imlectl.evaluation.kinds import task_problem
    from imlectl.evaluation.options import Common, task_options
    from imlectl.evaluation.summaries import Maze2DSummary, NavigationSummary
    from imlectl.models.fastest import choose_runtime, network_has_attention
    from imlectl.planners.registry import planner_spec

    given = {
        "candidates": candidates, "episodes": episodes, "multi_task": multi_task, "value": value,
        "max_steps": max_steps, "calibration": calibration, "data": data, "scenes": scenes, "radius": radius,
        "protocol": protocol,
        "closed_loop": closed_loop, "rate": rate, "cost": tuple(cost or ()), "mppi": tuple(mppi or ()),
        "pedestrians": pedestrians, "observe": observe, "start": start,
    }  # fmt: skip
    options = task_options(task, given)  # refuses an option of another domain, before any work
    configure_compute(threads)
    _share_cores(threads, workers)
    # validated once, for every task; the settings not given are the fastest for this machine's planner
    spec = planner_spec(planner)
    attention = spec.compiled_graph and network_has_attention(checkpoint, value)
    runtime = choose_runtime(dtype, graph, layout, device, spec.compiled_graph, task_problem(task), attention)
    common = Common(task, planner, checkpoint, seed, out, runtime, workers)
    if spec.compiled_graph:  # a compiled graph's first plans wait 20-80 s for it: say why
        console.print(runtime_note(runtime), highlight=False)
    warnings = slow_bf16_warnings(runtime.dtype) if device == "cpu" else []
    with progress_bar(f"evaluating {planner} on {task}", options.progress_total, warnings) as advance:
        summary = options.evaluate(common, advance)
    if isinstance(summary, NavigationSummary):
        console.print(f"[green]{task}[/green] {planner}: " + _navigation_line(summary) + f" -> {out}")
        return
    _print_scores(task, planner, summary, out)
    if isinstance(summary, Maze2DSummary):
        console.print(_start_cell_table(out))


def _share_cores(threads: int, workers: int) -> None:
    """--threads is per process; left at 0 with several workers, each gets max(1, torch's default // workers)."""
    if threads == 0 and workers > 1:
        import torch

        torch.set_num_threads(max(1, torch.get_num_threads() // workers))


def _print_scores(task: str, planner: str, summary: EpisodeSummary, out: Path) -> None:
    console.print(
        f"[green]{task}[/green] {planner}: score {summary.score_mean:.1f} ± {summary.score_se:.1f} "
        f"over {summary.episodes} episodes; plan latency median {summary.latency_median_ms:.2f} ms, "
        f"p95 {summary.latency_p95_ms:.2f} ms -> {out}"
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


def _navigation_line(summary: NavigationSummary) -> str:
    line = (
        f"collision {summary.collision_rate_0p5m:.1%} (0.5 m) / {summary.collision_rate_0p7m:.1%} (0.7 m), "
        f"goal error {summary.goal_error_m:.3f} m, jerk {summary.jerk_mps3:.3f} m/s^3, "
        f"{summary.plans_per_s:.1f} plans/s, latency p50 {summary.latency_median_ms:.2f} ms "
        f"p99 {summary.latency_p99_ms:.2f} ms"
    )
    if summary.protocol == "replan":
        line += ", replanned at every data step"
    if summary.closed_loop:
        line += f", achieved {summary.achieved_rate_hz:.1f} Hz, {summary.deadline_misses} deadline misses"
    return line


def register(app: typer.Typer) -> None:
    app.command("eval")(evaluate)
