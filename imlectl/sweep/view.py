"""The live table of a sweep's units and their states (rich), or one plain line per change in a log."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

from rich.console import Console, Group
from rich.live import Live
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from imlectl.sweep.plan import Unit

STATES = ("queued", "running", "retrying", "done", "reused", "failed")
_STYLES = {"running": "cyan", "retrying": "yellow", "done": "green", "reused": "green", "failed": "bold red"}
_MAX_ROWS = 30  # past this many units the table shows the active and failed ones only


@dataclass
class Entry:
    """A unit's state: queued, running (its stage), retrying, done, reused (finished by an earlier run) or failed."""

    unit: Unit
    state: str = "queued"
    stage: str = ""
    attempts: int = 0
    submitted: float = 0.0  # time.monotonic() of the last submission
    started: float = 0.0  # and of the first stage seen running since (0: none yet)
    seconds: float = 0.0
    error: str | None = None
    log: str | None = None


class SweepView:
    """Shows `entries` while the block runs: a live table on a terminal, else a line per finished unit."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.entries: list[Entry] = []
        self.live = Live(console=console, auto_refresh=False, transient=False) if console.is_terminal else None

    def __enter__(self) -> SweepView:
        if self.live is not None:
            self.live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.live is not None:
            self.refresh()
            self.live.stop()

    def add(self, entries: Iterable[Entry]) -> None:
        self.entries += list(entries)
        self.refresh()

    def changed(self, entry: Entry) -> None:
        """Note a change of `entry`'s state."""
        if self.live is None and entry.state in ("done", "retrying", "failed"):
            note = f": {escape(entry.error or '')}" if entry.state != "done" else ""
            self.console.print(f"{entry.state} {escape(entry.unit.id)} ({entry.seconds:.1f} s){note}", highlight=False)
        self.refresh()

    def refresh(self) -> None:
        if self.live is not None:
            self.live.update(self._render(), refresh=True)

    def _render(self) -> Group:
        counts = Counter(entry.state for entry in self.entries)
        line = Text(" · ".join(f"{state} {counts[state]}" for state in STATES if counts[state]))
        shown = self.entries
        if len(shown) > _MAX_ROWS:
            shown = [e for e in shown if e.state in ("running", "retrying", "failed")][:_MAX_ROWS]
        table = Table("unit", "state", "attempts", "time", "note", title="imlectl sweep", title_justify="left")
        now = time.monotonic()
        for entry in shown:
            running = entry.state in ("running", "retrying")
            seconds = now - (entry.started or entry.submitted) if running else entry.seconds
            state = entry.state + (f" {entry.stage}" if running and entry.stage else "")
            table.add_row(
                escape(entry.unit.id),
                Text(state, style=_STYLES.get(entry.state, "")),
                str(entry.attempts),
                "" if entry.state == "queued" else f"{seconds:.0f} s",
                escape(entry.error or ""),
            )
        return Group(table, line)
