"""`imlectl diagnose`: what an IMLE checkpoint generates for its own data's conditions."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import Seed, Threads, configure_compute


def diagnose(
    checkpoint: Annotated[Path, typer.Option("--checkpoint", help="An IMLE run folder from `imlectl train`.")],
    data: Annotated[
        Path,
        typer.Option(
            "--data",
            help="Its windows artifact, or other data of its env as held-out windows (windows, eth-ucy-windows).",
        ),
    ],
    out: Annotated[
        Path | None, typer.Option("--out", help="Diagnostics artifact folder to write (none: print only).")
    ] = None,
    weights: Annotated[
        Path | None,
        typer.Option("--weights", help="D4RL: the weights artifact of the run: each window's weight, and by step."),
    ] = None,
    windows: Annotated[
        int,
        typer.Option(
            "--windows", help="D4RL: up to N episode-start windows and N later ones; navigation: N test windows."
        ),
    ] = 256,
    candidates: Annotated[
        int | None, typer.Option("--candidates", help="K per window (default: the preset's plan.num_candidates).")
    ] = None,
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Candidate spread, min-of-K distance to the data, first-action error at episode starts, weight by episode step
    and (Maze2D) the largest per-step displacement of plans and data; n/a where a quantity does not apply."""
    from imlectl.artifacts import check_output
    from imlectl.diagnostics.generator import DIAGNOSTICS_KIND, prepare_diagnosis, run_diagnosis

    configure_compute(threads)
    if out is not None:
        check_output(out, DIAGNOSTICS_KIND, [checkpoint, data, *([weights] if weights else [])])
    diagnosis = prepare_diagnosis(checkpoint, data, weights=weights, seed=seed, windows=windows, candidates=candidates)
    warnings = []
    if diagnosis.num_candidates == 1:
        warnings.append("one candidate per window: its spread is 0 by definition; pass --candidates K for a spread")
    count = len(diagnosis.probe.window_ids)
    with progress_bar(f"diagnosing {count} windows", count, warnings) as advance:
        result = run_diagnosis(diagnosis, out, advance)
    console.print(_summary_table(result["config"], result["summary"]))
    if out is not None:
        console.print(f"[green]diagnosed[/green] {checkpoint} -> {out}")


def _summary_table(config: dict[str, Any], rows: list[dict[str, Any]]) -> Table:
    title = (
        f"{config['env']} ({config['domain']}), step {config['checkpoint_step']}, "
        f"K = {config['num_candidates']}, seed {config['seed']}"
    )
    table = Table("quantity", "windows", "value", "note", title=title)
    for row in rows:
        value = "n/a" if row["value"] is None else f"{row['value']:.4g}"
        windows = "" if row["windows"] is None else str(row["windows"])
        table.add_row(row["quantity"], windows, value, row["note"])
    return table


def register(app: typer.Typer) -> None:
    app.command("diagnose")(diagnose)
