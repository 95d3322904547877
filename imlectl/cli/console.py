"""Rich consoles and the progress bar shared by every command."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

console = Console()
error_console = Console(stderr=True)


def print_error(message: str) -> None:
    """One red line on stderr."""
    error_console.print(f"[bold red]error:[/bold red] {escape(message)}", soft_wrap=True)


def print_warning(message: str) -> None:
    """One yellow line on stderr: the command goes on."""
    error_console.print(f"[bold yellow]warning:[/bold yellow] {escape(message)}", soft_wrap=True)


@contextlib.contextmanager
def progress_bar(description: str, total: int, warnings: Sequence[str] = ()) -> Iterator[Callable[[int], None]]:
    """A rich progress bar; yields `advance(n)` to pass to library calls as their progress callback.

    The bar, and each of `warnings` above it, appear at the first `advance` call, so input errors raised before
    any work print alone.
    """
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    progress = Progress(*columns, console=error_console, transient=False)
    task = progress.add_task(description, total=total)

    def advance(n: int = 1) -> None:
        if not progress.live.is_started:
            for message in warnings:
                print_warning(message)
            progress.start()
        progress.advance(task, n)

    try:
        yield advance
    finally:
        if progress.live.is_started:
            progress.stop()
