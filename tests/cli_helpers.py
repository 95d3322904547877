"""Running the CLI in-process from tests: the one-line refusals every stage owes bad input."""

from __future__ import annotations

import pytest

from imlectl.cli import main


def one_error_line(capsys: pytest.CaptureFixture, *args: str) -> str:
    """The CLI's one stderr line for `args`, asserting exit 2 and no traceback."""
    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exit_info.value.code == 2 and "Traceback" not in err and len(lines) == 1, err
    assert lines[0].startswith("error: "), lines[0]
    return lines[0]
