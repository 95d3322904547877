"""D4RL Maze2D (maze2d-*-v1): layouts and constants, and the mujoco environment.

`Maze2DEnv` is imported on first use, so the layouts load without mujoco (fast CLI start-up).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from imlectl.envs.maze2d.layouts import (
    DATASET_STEPS,
    EMPTY,
    GOAL,
    MAX_EPISODE_STEPS,
    MAZES,
    REF_SCORES,
    WALL,
    check_maze,
    env_name,
    free_cells,
    goal_cell,
    normalized_score,
    parse_layout,
)

if TYPE_CHECKING:
    from imlectl.envs.maze2d.env import Maze2DEnv

__all__ = [
    "DATASET_STEPS",
    "EMPTY",
    "GOAL",
    "MAX_EPISODE_STEPS",
    "MAZES",
    "REF_SCORES",
    "WALL",
    "Maze2DEnv",
    "check_maze",
    "env_name",
    "free_cells",
    "goal_cell",
    "normalized_score",
    "parse_layout",
]


def __getattr__(name: str) -> Any:
    if name == "Maze2DEnv":
        from imlectl.envs.maze2d.env import Maze2DEnv

        return Maze2DEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
