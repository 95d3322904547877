"""The three evaluation artifact kinds, the tasks each covers, and how a legacy `evaluation` artifact is read.

Maze2D and D4RL locomotion evaluations are episodes (`results.py`, `locomotion.py`), UCY navigation
evaluations scenes (`navigation.py`). Artifacts written under the one legacy kind `evaluation` (schema 1) are
read as the kind of their `config["task"]`, schema 1 of that kind (`legacy_evaluation_kind`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

from imlectl.artifacts.registry import ArtifactKind, register_kind

MAZE2D_TASKS: Final[tuple[str, ...]] = ("maze2d-umaze", "maze2d-medium", "maze2d-large")
NAVIGATION_TASK: Final[str] = "ucy"
LOCOMOTION_TASKS: Final[tuple[str, ...]] = ("hopper", "walker2d", "halfcheetah")  # D4RL locomotion, gymnasium -v4
TASKS: Final[tuple[str, ...]] = (*MAZE2D_TASKS, NAVIGATION_TASK, *LOCOMOTION_TASKS)  # `imlectl eval --task`


def task_problem(task: str) -> str:
    """The planning problem of eval `task` whose fastest dtype the default rule picks (imlectl/models/fastest.py
    PROBLEMS): maze2d, locomotion or navigation."""
    if task in MAZE2D_TASKS:
        return "maze2d"
    return "locomotion" if task in LOCOMOTION_TASKS else "navigation"


MAZE2D_EVALUATION_KIND: Final[str] = "maze2d-evaluation"
MAZE2D_EVALUATION_SCHEMA_VERSION: Final[int] = 1
LOCOMOTION_EVALUATION_KIND: Final[str] = "locomotion-evaluation"
LOCOMOTION_EVALUATION_SCHEMA_VERSION: Final[int] = 1
NAVIGATION_EVALUATION_KIND: Final[str] = "navigation-evaluation"
NAVIGATION_EVALUATION_SCHEMA_VERSION: Final[int] = 1
EVALUATION_KINDS: Final[tuple[str, ...]] = (
    MAZE2D_EVALUATION_KIND,
    LOCOMOTION_EVALUATION_KIND,
    NAVIGATION_EVALUATION_KIND,
)

_SUMMARY_INSPECTOR = "imlectl.cli.inspectors:evaluation_summary"
register_kind(
    ArtifactKind(
        MAZE2D_EVALUATION_KIND,
        MAZE2D_EVALUATION_SCHEMA_VERSION,
        "`eval` on a Maze2D task: episodes, score by start cell, per-plan latency, summary, rollouts",
        _SUMMARY_INSPECTOR,
    )
)
register_kind(
    ArtifactKind(
        LOCOMOTION_EVALUATION_KIND,
        LOCOMOTION_EVALUATION_SCHEMA_VERSION,
        "`eval` on a D4RL locomotion task: episodes, per-plan latency, summary, rollouts",
        _SUMMARY_INSPECTOR,
    )
)
register_kind(
    ArtifactKind(
        NAVIGATION_EVALUATION_KIND,
        NAVIGATION_EVALUATION_SCHEMA_VERSION,
        "`eval --task ucy`: per-scene metrics, per-plan latency, summary, rollouts with the pedestrians",
        _SUMMARY_INSPECTOR,
    )
)


def legacy_evaluation_kind(config: Mapping[str, Any]) -> str | None:
    """The current kind a legacy `evaluation` manifest with `config` is read as; None when its task is unknown."""
    task = config.get("task") if isinstance(config, Mapping) else None
    if task in MAZE2D_TASKS:
        return MAZE2D_EVALUATION_KIND
    if task in LOCOMOTION_TASKS:
        return LOCOMOTION_EVALUATION_KIND
    if task == NAVIGATION_TASK:
        return NAVIGATION_EVALUATION_KIND
    return None
