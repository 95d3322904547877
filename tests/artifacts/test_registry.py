"""The artifact kind registry: every kind a writer uses is registered once, and legacy `evaluation` artifacts are
read as the evaluation kind of their task."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from imlectl.artifacts import Manifest, atomic_directory, read_manifest, write_manifest, write_table
from imlectl.artifacts.atomic import check_output
from imlectl.artifacts.manifest import check_schema
from imlectl.artifacts.registry import LEGACY_KINDS, ArtifactKind, current_kind, register_kind, registered_kinds
from imlectl.errors import ArtifactError
from imlectl.evaluation.kinds import (
    EVALUATION_KINDS,
    LOCOMOTION_EVALUATION_KIND,
    MAZE2D_EVALUATION_KIND,
    NAVIGATION_EVALUATION_KIND,
)

PACKAGE = Path(__file__).resolve().parents[2] / "imlectl"
LEGACY_TASKS = {"maze2d-umaze": MAZE2D_EVALUATION_KIND, "hopper": LOCOMOTION_EVALUATION_KIND}
LEGACY_TASKS |= {"ucy": NAVIGATION_EVALUATION_KIND}


def _kind_constants() -> dict[str, str]:
    """Every module-level `NAME_KIND = "..."` in the package: "module:NAME" -> kind."""
    found = {}
    for file in sorted(PACKAGE.rglob("*.py")):
        for node in ast.parse(file.read_text()).body:
            target = node.targets[0] if isinstance(node, ast.Assign) else getattr(node, "target", None)
            value = getattr(node, "value", None)
            if isinstance(target, ast.Name) and target.id.endswith("_KIND") and isinstance(value, ast.Constant):
                found[f"{file.relative_to(PACKAGE)}:{target.id}"] = value.value
    return found


def test_every_kind_constant_is_registered_once() -> None:
    kinds = registered_kinds()
    constants = _kind_constants()
    assert len(constants) == len(set(constants.values())), constants  # one constant per kind
    assert set(constants.values()) == set(kinds), set(constants.values()) ^ set(kinds)
    assert not set(kinds) & set(LEGACY_KINDS)
    for kind in kinds.values():
        assert kind.schema_version >= 1 and kind.description
        if kind.inspector is not None:
            assert callable(kind.load_inspector()), kind.inspector


def test_a_second_record_of_a_name_is_refused() -> None:
    kinds = registered_kinds()
    register_kind(kinds[MAZE2D_EVALUATION_KIND])  # the same record again: a re-import
    with pytest.raises(ValueError, match="registered twice"):
        register_kind(ArtifactKind(MAZE2D_EVALUATION_KIND, 2, "another"))
    with pytest.raises(ValueError, match="registered twice"):
        register_kind(ArtifactKind("evaluation", 1, "the legacy name"))
    assert registered_kinds()[MAZE2D_EVALUATION_KIND] == kinds[MAZE2D_EVALUATION_KIND]


def legacy_evaluation(out: Path, task: str) -> Path:
    """A minimal evaluation artifact of `task` under the legacy kind `evaluation`."""
    summary = {"task": task, "planner": "imle", "episodes": 1}
    with atomic_directory(out, "evaluation") as tmp:
        write_table(tmp / "summary.parquet", {k: [v] for k, v in summary.items()})
        write_manifest(tmp, Manifest("evaluation", 1, "eval", {"task": task, "summary": summary}))
    return out


@pytest.mark.parametrize(("task", "kind"), LEGACY_TASKS.items())
def test_a_legacy_evaluation_is_read_as_the_kind_of_its_task(tmp_path: Path, task: str, kind: str) -> None:
    out = legacy_evaluation(tmp_path / "ev", task)
    assert current_kind("evaluation", {"task": task}) == kind
    assert read_manifest(out).kind == kind
    assert read_manifest(out, kind).kind == kind
    assert read_manifest(out, "evaluation").kind == kind  # the legacy name still matches
    check_schema(out, read_manifest(out))
    check_output(out, kind)  # a writer of that kind may replace it
    other = next(k for k in EVALUATION_KINDS if k != kind)
    with pytest.raises(ArtifactError, match=f"holds a '{kind}' artifact, this command writes '{other}'"):
        check_output(out, other)
    with pytest.raises(ArtifactError, match=f"expected an artifact of kind {other}, found kind '{kind}'"):
        read_manifest(out, other)


def test_a_legacy_evaluation_of_an_unknown_task_keeps_its_name(tmp_path: Path) -> None:
    out = legacy_evaluation(tmp_path / "ev", "pong")
    assert read_manifest(out).kind == "evaluation"
    with pytest.raises(ArtifactError, match="found kind 'evaluation'"):
        read_manifest(out, MAZE2D_EVALUATION_KIND)
    with pytest.raises(ArtifactError, match="kind 'evaluation' is not an imlectl artifact kind"):
        check_schema(out, read_manifest(out))
