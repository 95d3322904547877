"""Progress in a log: when stderr is not a terminal the bar also prints plain lines as the work goes on."""

import io

import pytest
from rich.console import Console

from imlectl.cli import console


def test_a_log_gets_progress_lines_while_the_work_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    log = io.StringIO()
    monkeypatch.setattr(console, "error_console", Console(file=log, force_terminal=False, width=200))
    monkeypatch.setattr(console, "LOG_PROGRESS_EVERY_S", 0.0)
    with console.progress_bar("training maze2d-umaze", 4) as advance:
        for _ in range(4):
            advance(1)
            assert "training maze2d-umaze:" in log.getvalue()  # printed before the bar ends
    lines = [line for line in log.getvalue().splitlines() if line.startswith("training maze2d-umaze:")]
    assert [line.split(": ")[1].split(" ")[0] for line in lines] == ["1/4", "2/4", "3/4", "4/4"]
    assert "(50.0%)" in lines[1]
