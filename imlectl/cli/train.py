"""`imlectl train`: train a cIMLE generator from a preset."""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console, print_warning, progress_bar
from imlectl.cli.options import Overrides, Seed, Threads, configure_compute, slow_bf16_warnings
from imlectl.errors import ConfigError
from imlectl.families import FAMILIES

_SHORT_PRESETS = "; ".join(  # the families' own presets by their short names (imlectl/families.py)
    f"--model {spec.name} --preset {first} trains {spec.presets[first]}"
    + (f" (also {', '.join(rest)})" if rest else "")
    for spec in FAMILIES.values()
    if spec.presets
    for first, *rest in [list(spec.presets)]
)


def train(
    preset: Annotated[str, typer.Option("--preset", help=f"Preset name, e.g. maze2d-umaze ({_SHORT_PRESETS}).")],
    data: Annotated[Path, typer.Option("--data", help="Windows artifact from `imlectl data prepare`.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (the checkpoint artifact).")],
    model: Annotated[
        str, typer.Option("--model", help=f"Model family: {', '.join(FAMILIES)} (imlectl/families.py).")
    ] = "imle",
    steps: Annotated[int | None, typer.Option("--steps", help="Total gradient steps (default: the preset's).")] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the run in --out from its last checkpoint (or .OUT.previous).")
    ] = False,
    weights: Annotated[Path | None, typer.Option("--weights", help="Parquet of per-window weights.")] = None,
    overrides: Overrides = None,
    seed: Seed = 0,
    threads: Threads = 0,
    nproc: Annotated[
        int,
        typer.Option(
            "--nproc",
            help="Data-parallel processes on this machine (torchrun's --nproc-per-node; docs/scale.md). Under "
            "torchrun, leave it at 1.",
        ),
    ] = 1,
) -> None:
    """Train a generator (cIMLE: paper Algorithm 1) from a preset; kill it at any time and continue with --resume.

    SIGTERM or Ctrl-C saves a checkpoint at the next step a resumed run continues from exactly, then exits
    with 128 + the signal's number; a second one stops at once (the last checkpoint stays).
    """
    from imlectl.families import family_config
    from imlectl.training.distributed import join_process_group, leave_process_group
    from imlectl.training.run import train_model

    configure_compute(threads)
    extra = [f"train.steps={steps}"] if steps is not None else []
    config = family_config(model, preset, [*(overrides or []), *extra])
    if nproc != 1:  # the preset checked above, once, before the launch
        args = ["--preset", preset, "--data", str(data), "--out", str(out), "--model", model, "--seed", str(seed)]
        args += ["--threads", str(threads), *(["--steps", str(steps)] if steps is not None else [])]
        args += [*(["--resume"] if resume else []), *(["--weights", str(weights)] if weights else [])]
        _launch_local(nproc, threads, [*args, *[arg for item in overrides or [] for arg in ("--set", item)]])
    shard = join_process_group()
    warnings = slow_bf16_warnings(config.train.precision) if shard.is_main else []
    bar = progress_bar(f"training {preset}", config.train.steps, warnings) if shard.is_main else _no_progress()
    try:
        with bar as advance, stop_signals() as stopped:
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
                shard=shard,
            )
    finally:
        leave_process_group()
    if stopped.signal is not None:
        if shard.is_main:
            print_warning(f"stopped by {stopped.signal.name} at step {info.step}, checkpoint saved; --resume continues")
        raise typer.Exit(128 + stopped.signal.value)
    if shard.is_main:
        workers = f" on {shard.world_size} processes" if shard.world_size > 1 else ""
        console.print(f"[green]trained[/green] {preset} to step {info.step}{workers} -> {out}")


def _launch_local(nproc: int, threads: int, train_args: list[str]) -> None:
    """Run `imlectl train TRAIN_ARGS` on `nproc` local processes (torchrun's launcher) and exit with its code."""
    from imlectl.training.distributed import launch_local

    if nproc < 1:
        raise ConfigError(f"--nproc must be >= 1, got {nproc}")
    if "WORLD_SIZE" in os.environ:
        raise ConfigError("--nproc: this command already runs under torchrun; leave --nproc out")
    raise typer.Exit(launch_local(nproc, threads, ["train", *train_args]))


@contextlib.contextmanager
def _no_progress() -> Iterator[None]:
    """The progress callback of a rank that does not draw the bar: none."""
    yield None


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
