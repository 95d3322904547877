"""`imlectl sweep`: a grid of imlectl stages (train -> eval) as jobs on Ray, under one sweep folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from imlectl.cli.console import console, error_console, print_error


def sweep(
    spec: Annotated[Path, typer.Argument(help="Sweep spec (TOML), e.g. sweeps/maze2d-table-iii.toml.")],
    out: Annotated[
        Path,
        typer.Option("--out", help="Sweep folder: every job's artifacts and results.parquet; a rerun continues it."),
    ],
    address: Annotated[
        str | None, typer.Option("--address", help="An existing Ray cluster (default: start a local Ray).")
    ] = None,
    seeds: Annotated[
        int | None, typer.Option("--seeds", help="Replace the spec's seed axis with seeds 0..N-1.")
    ] = None,
    cpus: Annotated[int | None, typer.Option("--cpus", help="CPUs the local Ray may use (default: all).")] = None,
    imlectl: Annotated[
        Path | None,
        typer.Option("--imlectl", help="The imlectl executable the stages run (default: this environment's)."),
    ] = None,
) -> None:
    """Run a spec's grid of train -> eval jobs on Ray (the cluster extra); rerun to finish what is left.

    Each job runs imlectl commands as subprocesses, writing the same artifacts as by hand under
    SWEEP/jobs/JOB; setup stages (data generate, prepare) run first, once. A finished stage (its artifact
    valid, from the same command) is skipped; a failed job is retried once, then listed as failed, and the
    exit code is 1. `imlectl report --in SWEEP` aggregates the results over seeds (docs/scale.md).
    """
    from imlectl.sweep.run import sweep as run_sweep

    outcome = run_sweep(spec, out, error_console, address, seeds, cpus, imlectl)
    for entry in outcome.failed:
        print_error(f"{entry.unit.id} failed after {entry.attempts} attempt(s): {entry.error} (log: {entry.log})")
    if outcome.results is None:
        print_error("a setup stage failed; no job ran")
        raise typer.Exit(1)
    done = len(outcome.entries) - len(outcome.failed)
    reused = sum(entry.state == "reused" for entry in outcome.entries)
    console.print(
        f"[green]sweep[/green] {done} of {len(outcome.entries)} job(s) done ({reused} already done), "
        f"{len(outcome.failed)} failed -> {escape(str(outcome.results))}"
    )
    if outcome.failed:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)
