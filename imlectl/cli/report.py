"""`imlectl report`: evaluation artifacts -> Markdown and plots."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console


def report(
    inputs: Annotated[
        list[Path],
        typer.Option(
            "--in", help="Evaluation, plan-benchmark, training-run or sweep artifact(s); repeat --in for several."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help="Report folder to write.")],
) -> None:
    """Write report.md: score tables, plots of planned and executed paths, the per-plan latency split, loss curves,
    sweeps aggregated over seeds (mean ± s.e.)."""
    from imlectl.reports.markdown import write_report

    path = write_report(inputs, out)
    console.print(f"[green]report[/green] -> {path}")


def register(app: typer.Typer) -> None:
    app.command("report")(report)
