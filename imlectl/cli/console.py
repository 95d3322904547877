"""Rich consoles and the progress bar shared by every command."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

console = Console()
error_console = Console(stderr=True)
LOG_PROGRESS_EVERY_S = 30.0  # seconds between the progress lines printed when stderr is not a terminal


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
    any work print alone. When stderr is not a terminal (a log file, CI), where a live bar shows nothing until
    the end, a plain line with the count, the rate and the time left is printed every LOG_PROGRESS_EVERY_S.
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
    logged = {"at": time.monotonic()}

    def advance(n: int = 1) -> None:
        if not progress.live.is_started:
            for message in warnings:
                print_warning(message)
            progress.start()
        progress.advance(task, n)
        now = time.monotonic()
        if not error_console.is_terminal and now - logged["at"] >= LOG_PROGRESS_EVERY_S:
            logged["at"] = now
            error_console.print(_progress_line(progress.tasks[0]), highlight=False)

    try:
        yield advance
    finally:
        if progress.live.is_started:
            progress.stop()


def _progress_line(task: Task) -> str:
    """`description: done/total (pct%), rate/s, elapsed, left` for a log."""
    done, total = int(task.completed), int(task.total or 0)
    rate = task.speed or 0.0
    left = f"{(total - done) / rate:,.0f} s left" if rate > 0 and total else "time left unknown"
    pct = f" ({100 * done / total:.1f}%)" if total else ""
    return f"{task.description}: {done:,}/{total:,}{pct}, {rate:,.2f}/s, {task.elapsed or 0:,.0f} s elapsed, {left}"
