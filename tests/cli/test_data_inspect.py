"""`imlectl data inspect` dispatches through the artifact kind registry: each evaluation kind shows its summary,
a legacy `evaluation` artifact is shown as the kind of its task, an unknown kind gets the generic part."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from imlectl.artifacts import Manifest, atomic_directory, write_manifest, write_table
from imlectl.cli import app
from imlectl.evaluation.kinds import LOCOMOTION_EVALUATION_KIND, MAZE2D_EVALUATION_KIND, NAVIGATION_EVALUATION_KIND

TASKS = {MAZE2D_EVALUATION_KIND: "maze2d-umaze", LOCOMOTION_EVALUATION_KIND: "hopper"}
TASKS |= {NAVIGATION_EVALUATION_KIND: "ucy"}


def _artifact(out: Path, kind: str, config: dict) -> Path:
    with atomic_directory(out, kind) as tmp:
        write_table(tmp / "summary.parquet", {"planner": ["imle"]})
        write_manifest(tmp, Manifest(kind, 1, "eval", config))
    return out


def _inspect(path: Path) -> str:
    shown = CliRunner().invoke(app, ["data", "inspect", str(path)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    return shown.output


@pytest.mark.parametrize("written_as", ["current", "legacy"])
@pytest.mark.parametrize(("kind", "task"), TASKS.items())
def test_inspect_an_evaluation(tmp_path: Path, kind: str, task: str, written_as: str) -> None:
    summary = {"task": task, "planner": "imle", "score_mean": 61.5}
    config = {"task": task, "seed": 3, "summary": summary}
    out = _artifact(tmp_path / "ev", kind if written_as == "current" else "evaluation", config)
    shown = _inspect(out)
    assert f"kind {kind}, schema 1" in shown
    assert "summary" in shown and "score_mean" in shown and "61.5" in shown
    assert "seed" in shown  # the generic config table


def test_inspect_an_unknown_kind(tmp_path: Path) -> None:
    shown = _inspect(_artifact(tmp_path / "x", "something-else", {"seed": 3, "summary": {"score_mean": 61.5}}))
    assert "kind something-else, schema 1" in shown and "seed" in shown
    assert "score_mean" not in shown  # no inspector: the summary is not shown
