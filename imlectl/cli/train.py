"""`imlectl train`: train a cIMLE generator from a preset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import Overrides, Seed, Threads, configure_compute, slow_bf16_warnings


def train(
    preset: Annotated[str, typer.Option("--preset", help="Preset name, e.g. maze2d-umaze.")],
    data: Annotated[Path, typer.Option("--data", help="Windows artifact from `imlectl data prepare`.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (the checkpoint artifact).")],
    model: Annotated[
        str, typer.Option("--model", help="Model family: imle, diffusion, cfm, or value (locomotion).")
    ] = "imle",
    steps: Annotated[int | None, typer.Option("--steps", help="Total gradient steps (default: the preset's).")] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the run in --out from its last checkpoint (or .OUT.previous).")
    ] = False,
    weights: Annotated[Path | None, typer.Option("--weights", help="Parquet of per-window weights.")] = None,
    overrides: Overrides = None,
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Train a generator (cIMLE: paper Algorithm 1) from a preset; kill it at any time and continue with --resume."""
    from imlectl.config import resolve_preset
    from imlectl.training.run import train_model

    configure_compute(threads)
    extra = [f"train.steps={steps}"] if steps is not None else []
    config = resolve_preset(preset, [*(overrides or []), *extra])
    warnings = slow_bf16_warnings(config.train.precision)
    with progress_bar(f"training {preset}", config.train.steps, warnings) as advance:
        info = train_model(
            data,
            out,
            config,
            seed=seed,
            family=model,
            resume=resume,
            weights=weights,
            progress=advance,
            on_start=advance,
        )
    console.print(f"[green]trained[/green] {preset} to step {info.step} -> {out}")


def register(app: typer.Typer) -> None:
    app.command("train")(train)
