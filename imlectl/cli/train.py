"""`imlectl train`: train a cIMLE generator from a preset."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console, print_warning, progress_bar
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
    """Train a generator (cIMLE: paper Algorithm 1) from a preset; kill it at any time and continue with --resume.

    SIGTERM or Ctrl-C saves a checkpoint at the next step a resumed run continues from exactly, then exits
    with 128 + the signal's number; a second one stops at once (the last checkpoint stays).
    """
    from imlectl.config import resolve_preset
    from imlectl.training.run import train_model

    configure_compute(threads)
    extra = [f"train.steps={steps}"] if steps is not None else []
    config = resolve_preset(preset, [*(overrides or []), *extra])
    warnings = slow_bf16_warnings(config.train.precision)
    with progress_bar(f"training {preset}", config.train.steps, warnings) as advance, stop_signals() as stopped:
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
            stop_requested=lambda: stopped.signal is not None,
        )
    if stopped.signal is not None:
        print_warning(f"stopped by {stopped.signal.name} at step {info.step}, checkpoint saved; --resume continues")
        raise typer.Exit(128 + stopped.signal.value)
    console.print(f"[green]trained[/green] {preset} to step {info.step} -> {out}")


@dataclass
class _StopSignal:
    signal: signal.Signals | None = None


@contextlib.contextmanager
def stop_signals() -> Iterator[_StopSignal]:
    """While active, SIGTERM and SIGINT ask training to stop at its next resumable step (a second one stops
    at once); the previous handlers come back on exit."""
    stopped = _StopSignal()
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}

    def request_stop(signum: int, frame: object) -> None:
        stopped.signal = signal.Signals(signum)
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    for sig in previous:
        signal.signal(sig, request_stop)
    try:
        yield stopped
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def register(app: typer.Typer) -> None:
    app.command("train")(train)
