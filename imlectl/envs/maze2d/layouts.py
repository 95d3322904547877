"""D4RL Maze2D layouts, episode lengths, reference scores and dataset sizes.

Follows D4RL (Farama-Foundation/D4RL): `d4rl/pointmaze/maze_model.py` (U_MAZE, MEDIUM_MAZE, LARGE_MAZE,
`parse_maze`, `empty_and_goal_locations`), `d4rl/pointmaze/__init__.py` (maze2d-*-v1 registrations:
max_episode_steps, ref_min_score, ref_max_score) and `scripts/generation/generate_maze2d_datasets.py`
(dataset sizes).

Deviations: none in the data. `parse_layout` takes a maze name rather than a layout string, and an
unknown tile or name raises `ConfigError` instead of `ValueError`.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from imlectl.errors import ConfigError

# Tile codes of D4RL's parse_maze.
WALL: Final = 10
EMPTY: Final = 11
GOAL: Final = 12

# Rows top to bottom, separated by a backslash as in D4RL; '#' wall, 'O' free, 'G' goal.
U_MAZE: Final = "#####\\#GOO#\\###O#\\#OOO#\\#####"
MEDIUM: Final = "########\\#OO##OO#\\#OO#OOO#\\##OOO###\\#OO#OOO#\\#O#OO#O#\\#OOO#OG#\\########"
LARGE: Final = (
    "############\\#OOOO#OOOOO#\\#O##O#O#O#O#\\#OOOOOO#OOO#\\#O####O###O#\\"
    "#OO#O#OOOOO#\\##O#O#O#O###\\#OO#OOO#OGO#\\############"
)

MAZES: Final = {"umaze": U_MAZE, "medium": MEDIUM, "large": LARGE}
MAX_EPISODE_STEPS: Final = {"umaze": 300, "medium": 600, "large": 800}
# (ref_min_score, ref_max_score) of maze2d-*-v1: a random policy and the waypoint controller.
REF_SCORES: Final = {"umaze": (23.85, 161.86), "medium": (13.13, 277.39), "large": (6.7, 273.99)}
# Steps in the official maze2d-*-v1 datasets.
DATASET_STEPS: Final = {"umaze": 1_000_000, "medium": 2_000_000, "large": 4_000_000}

_TILES: Final = {"#": WALL, "O": EMPTY, "0": EMPTY, " ": EMPTY, "G": GOAL}

# In qpos coordinates (the ball's body sits at (1.2, 1.2), the wall of cell (r, c) at (r + 1, c + 1)), cell
# (r, c) spans [r + CELL_LOW, r + CELL_LOW + 1] x [c + CELL_LOW, c + CELL_LOW + 1].
CELL_LOW: Final = -0.7


def check_maze(maze: str) -> str:
    """Return `maze` if it names a known layout; raise ConfigError listing the known ones otherwise."""
    if maze not in MAZES:
        raise ConfigError(f"unknown maze {maze!r}; known: {', '.join(MAZES)}")
    return maze


def env_name(maze: str) -> str:
    """The D4RL environment id, e.g. `maze2d-umaze-v1`."""
    return f"maze2d-{check_maze(maze)}-v1"


def parse_layout(maze: str) -> np.ndarray:
    """The layout of `maze` as an int32 grid (rows, cols) of WALL / EMPTY / GOAL, as D4RL's parse_maze."""
    rows = MAZES[check_maze(maze)].strip().split("\\")
    grid = np.zeros((len(rows), len(rows[0])), dtype=np.int32)
    for row, line in enumerate(rows):
        for col, tile in enumerate(line):
            if tile not in _TILES:
                raise ConfigError(f"maze {maze!r}: unknown tile {tile!r} at row {row}, column {col}")
            grid[row, col] = _TILES[tile]
    return grid


def free_cells(grid: np.ndarray) -> list[tuple[int, int]]:
    """D4RL's `empty_and_goal_locations`: the 'O' cells in row-major order, then the 'G' cell(s)."""
    empty = [(int(r), int(c)) for r, c in zip(*np.nonzero(grid == EMPTY), strict=True)]
    goal = [(int(r), int(c)) for r, c in zip(*np.nonzero(grid == GOAL), strict=True)]
    return empty + goal


def position_cells(positions: np.ndarray) -> np.ndarray:
    """The (row, col) cells (N, 2) int64 holding qpos positions (N, 2)."""
    return np.floor(np.asarray(positions, dtype=np.float64) - CELL_LOW).astype(np.int64)


def goal_cell(grid: np.ndarray) -> tuple[int, int]:
    """The (row, col) of the single 'G' cell."""
    goals = np.argwhere(grid == GOAL)
    if len(goals) != 1:
        raise ConfigError(f"a Maze2D layout needs exactly one goal cell 'G', found {len(goals)}")
    return int(goals[0, 0]), int(goals[0, 1])


def normalized_score(maze: str, total_return: float) -> float:
    """D4RL's normalised score: 100 * (R - ref_min) / (ref_max - ref_min)."""
    low, high = REF_SCORES[check_maze(maze)]
    return 100.0 * (total_return - low) / (high - low)
