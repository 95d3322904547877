"""Maze2D training windows by the cell they start in: how many, and how many reach the evaluation goal.

A plan from a start cell can only be as good as the windows that start there: a cell whose windows rarely
reach the goal within H steps gives the generator little to copy for a single-task episode from it.
"""

from __future__ import annotations

import numpy as np

from imlectl.datasets.windows import MAZE2D_GOAL_RADIUS, WindowSet
from imlectl.envs.maze2d.layouts import goal_cell, parse_layout, position_cells


def maze_of(env: str) -> str:
    """The maze of a Maze2D env name: "maze2d-umaze-v1" -> "umaze"."""
    return env.removeprefix("maze2d-").rsplit("-v", 1)[0]


def windows_by_start_cell(windows: WindowSet) -> list[dict[str, float | int]]:
    """One row per start cell (row, col): its windows, the share whose ball comes within MAZE2D_GOAL_RADIUS of
    the evaluation goal at any step, and the share whose goal condition (last observation) is in the goal cell."""
    goal = np.asarray(goal_cell(parse_layout(maze_of(windows.env))), dtype=np.float64)
    positions = windows.normalizer.sliced(0, 2).unnormalize(windows.trajectories[:, :2]).astype(np.float64)
    at_goal = np.linalg.norm(positions - goal, axis=1) <= MAZE2D_GOAL_RADIUS
    reached = np.r_[0, np.cumsum(at_goal)]
    starts = windows.starts
    reaches = reached[starts + windows.horizon] - reached[starts] > 0
    first_cells = position_cells(positions[starts])
    last_cells = position_cells(positions[starts + windows.horizon - 1])
    ends_in_goal = (last_cells == goal.astype(np.int64)).all(axis=1)
    rows = []
    for cell in np.unique(first_cells, axis=0):
        mask = (first_cells == cell).all(axis=1)
        rows.append(
            {
                "row": int(cell[0]),
                "col": int(cell[1]),
                "windows": int(mask.sum()),
                "reach_goal": float(reaches[mask].mean()),
                "end_in_goal_cell": float(ends_in_goal[mask].mean()),
            }
        )
    return rows
