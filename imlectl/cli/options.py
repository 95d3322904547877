"""Options shared by several commands."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from imlectl.models.runtime import Runtime

FASTEST = "the fastest here"  # what --dtype, --graph and --layout default to (imlectl/models/fastest.py)


def check_seed(seed: int) -> int:
    """The --seed callback: a seed is a non-negative integer (numpy's generators refuse others)."""
    if seed < 0:
        from imlectl.errors import ConfigError

        raise ConfigError(f"--seed must be >= 0, got {seed}")
    return seed


Seed = Annotated[
    int,
    typer.Option(
        "--seed", callback=check_seed, help="Random seed; the same seed and inputs give the same bytes, timings aside."
    ),
]
Threads = Annotated[int, typer.Option("--threads", help="torch CPU threads (0: torch's default).")]
Overrides = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a preset value, e.g. --set train.lr=3e-4 (repeatable)."),
]


def configure_compute(threads: int, *, torch_threads: bool = True) -> None:
    """Apply --threads to torch (imports it; `torch_threads` False: check it only, for a planner without torch)
    and keep freed memory in the process heap (imlectl/allocator.py)."""
    if threads < 0:
        from imlectl.errors import ConfigError

        raise ConfigError(f"--threads must be >= 0, got {threads}")
    from imlectl.allocator import keep_freed_memory

    keep_freed_memory()
    if threads and torch_threads:
        import torch

        torch.set_num_threads(threads)


def slow_bf16_warnings(*precisions: str) -> list[str]:
    """A warning per precision that asks for bfloat16 this CPU has no fast kernels for (for `progress_bar`)."""
    from imlectl.cpu_features import slow_bf16_warning

    return [message for precision in dict.fromkeys(precisions) if (message := slow_bf16_warning(precision))]


def runtime_note(runtime: Runtime) -> str:
    """One console line: how the planner's network runs, and who chose that (the flags or the default rule)."""
    return f"network: {runtime.dtype}, {runtime.graph}, {runtime.layout} on {runtime.device} ({runtime.chosen_by})"
