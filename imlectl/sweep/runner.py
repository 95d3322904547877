"""Units as Ray tasks: the finished ones skipped, the others submitted with their resources, a failed one
retried once and then reported."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

from imlectl.sweep.plan import Unit
from imlectl.sweep.stages import UnitResult, log_path, run_unit, unit_done
from imlectl.sweep.view import Entry, SweepView

MAX_ATTEMPTS = 2  # a failed unit runs once more, then it is reported
_POLL_S = 0.5


class Runner:
    """Runs lists of units on Ray, showing their states in `view`; `start` initialises Ray before the first task."""

    def __init__(self, ray: ModuleType, view: SweepView, executable: str | None, start: Callable[[], None]) -> None:
        self.ray, self.view, self.executable, self.start = ray, view, executable, start
        self.remote = ray.remote(max_retries=0)(run_unit)
        self.cwd = os.getcwd()

    def run(self, units: list[Unit]) -> list[Entry]:
        """Run `units` (independent of each other) to their end; returns their entries, in order."""
        entries = [Entry(unit) for unit in units]
        self.view.add(entries)
        pending: dict[Any, Entry] = {}
        for entry in entries:
            if unit_done(entry.unit):
                entry.state = "reused"
                self.view.changed(entry)
            else:
                pending[self._submit(entry)] = entry
        while pending:
            ready, _ = self.ray.wait(list(pending), num_returns=1, timeout=_POLL_S)
            for ref in ready:
                entry = pending.pop(ref)
                self._finish(entry, self._result(ref, entry))
                if entry.state == "retrying":
                    pending[self._submit(entry)] = entry
            for entry in pending.values():
                _note_stage(entry)
            self.view.refresh()
        return entries

    def _submit(self, entry: Entry) -> Any:
        if not self.ray.is_initialized():
            self.start()
        unit = entry.unit
        entry.attempts += 1
        entry.submitted, entry.started = time.monotonic(), 0.0
        entry.state = "queued" if entry.attempts == 1 else "retrying"  # running once a stage starts
        options = {"num_cpus": unit.cpus, "num_gpus": unit.gpus}
        return self.remote.options(**options).remote(unit, self.executable, self.cwd)

    def _result(self, ref: Any, entry: Entry) -> UnitResult:
        try:
            return self.ray.get(ref)
        except self.ray.exceptions.RayError as exc:
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            return UnitResult(entry.unit.id, False, (), f"the Ray task failed: {message}")

    def _finish(self, entry: Entry, result: UnitResult) -> None:
        entry.seconds, entry.stage = result.seconds, ""
        entry.error, entry.log = result.error, result.log
        if result.ok:
            entry.state = "done"
        else:
            entry.state = "retrying" if entry.attempts < MAX_ATTEMPTS else "failed"
        self.view.changed(entry)


def _note_stage(entry: Entry) -> None:
    """The stage a submitted unit is in: the latest whose log was written since the unit was submitted."""
    started = time.time() - (time.monotonic() - entry.submitted)
    for stage in entry.unit.stages:
        try:
            if log_path(stage).stat().st_mtime >= started:
                entry.stage = stage.name
        except OSError:
            continue
    if entry.stage and not entry.started:
        entry.started = time.monotonic()
        entry.state = "running" if entry.state == "queued" else entry.state
