"""The docs can be followed from a clean clone: no absolute paths of a development machine, no history labels.

A figure is described by its command and machine ("the AVX2 machine"), not by when it was made ("stop 13",
"session 4", "issue 5"); a script that is not in the repository is called that, not cited by its path.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ABSOLUTE_PATH = re.compile(r"(?<![\w.:/~-])/(?:work|tmp|home|root|Users|mnt|scratch)/")
HISTORY_LABEL = re.compile(r"\b(?:stops?|sessions?|issues?) #?\d+", re.IGNORECASE)


def _documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "data").rglob("README.md"))]


def _hits(pattern: re.Pattern[str], text: str) -> list[str]:
    return [match.group(0) for match in pattern.finditer(text)]


def _offences(pattern: re.Pattern[str]) -> list[str]:
    found = []
    for path in _documents():
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            found += [f"{path.relative_to(ROOT)}:{number}: {hit}" for hit in _hits(pattern, line)]
    return found


def test_docs_hold_no_absolute_paths() -> None:
    assert (ROOT / "docs" / "benchmarks.md") in _documents()
    offences = _offences(ABSOLUTE_PATH)
    assert not offences, "absolute paths in the docs:\n" + "\n".join(offences)


def test_docs_hold_no_history_labels() -> None:
    offences = _offences(HISTORY_LABEL)
    assert not offences, "development-history labels in the docs:\n" + "\n".join(offences)


@pytest.mark.parametrize(
    ("text", "pattern", "expected"),
    [
        ("profiled (`/work/scratch/prof.py`) and /tmp/x", ABSOLUTE_PATH, ["/work/", "/tmp/"]),
        ("see /home/me/a and /root/b", ABSOLUTE_PATH, ["/home/", "/root/"]),
        ("https://example.org/home/page, data/policies, ./tmp/x, ~/work/y", ABSOLUTE_PATH, []),
        (
            "until stop 13, from Stops 14-15, session 4, issue #5",
            HISTORY_LABEL,
            ["stop 13", "Stops 14", "session 4", "issue #5"],
        ),
        ("the MPPI step 13, one session, the issue's target", HISTORY_LABEL, []),
    ],
)
def test_the_patterns(text: str, pattern: re.Pattern[str], expected: list[str]) -> None:
    assert _hits(pattern, text) == expected
