"""PNGs over the maze layout: planned and executed paths of a few episodes, and the score by start cell."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from imlectl.envs.maze2d import goal_cell, parse_layout  # noqa: E402
from imlectl.envs.maze2d.layouts import CELL_LOW, WALL  # noqa: E402

_LABEL_BOX = {"facecolor": "white", "alpha": 0.7, "linewidth": 0, "boxstyle": "round,pad=0.2"}  # readable on any colour


def plot_maze2d_episodes(maze: str, rollouts: dict[str, np.ndarray], out: Path, title: str, panels: int = 4) -> None:
    """Plot up to `panels` episodes side by side: walls, the plan (dashed), the executed path, start and target."""
    grid = parse_layout(maze)
    count = min(panels, len(rollouts["paths"]))
    fig, axes = plt.subplots(1, count, figsize=(3.2 * count, 3.4), squeeze=False)
    for episode, ax in enumerate(axes[0]):
        for r, c in zip(*np.nonzero(grid == WALL), strict=True):
            ax.add_patch(Rectangle((c + CELL_LOW, r + CELL_LOW), 1.0, 1.0, color="0.25"))
        plan, path = rollouts["plans"][episode], rollouts["paths"][episode]
        target = rollouts["targets"][episode]
        # horizontal axis = qpos[1] (column), vertical = qpos[0] (row), rows growing downwards as in the layout
        ax.plot(plan[:, 1], plan[:, 0], "--", color="tab:orange", lw=1.5, label="plan")
        ax.plot(path[:, 1], path[:, 0], "-", color="tab:blue", lw=1.2, label="executed")
        ax.plot(path[0, 1], path[0, 0], "o", color="tab:green", ms=7, label="start")
        ax.plot(target[1], target[0], "*", color="tab:red", ms=12, label="target")
        ax.set_xlim(CELL_LOW, grid.shape[1] + CELL_LOW)
        ax.set_ylim(grid.shape[0] + CELL_LOW, CELL_LOW)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"episode {episode}", fontsize=9)
    axes[0][0].legend(loc="lower left", fontsize=7, framealpha=0.9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def plot_start_cell_scores(maze: str, cells: pa.Table, out: Path, title: str, outline_goal: bool = True) -> None:
    """A heat map over the maze layout: each free cell coloured by the mean score of the episodes that start in it
    (with their count), walls dark, cells no episode started in left blank, and (`outline_goal`: the single-task
    target) the goal cell outlined in red."""
    grid = parse_layout(maze)
    scores = np.full(grid.shape, np.nan)
    rows, cols = cells.column("start_row").to_numpy(), cells.column("start_col").to_numpy()
    means, counts = cells.column("score_mean").to_numpy(), cells.column("episodes").to_numpy()
    scores[rows, cols] = means
    fig, ax = plt.subplots(figsize=(0.9 * grid.shape[1] + 1.6, 0.9 * grid.shape[0] + 0.8))
    image = ax.imshow(np.ma.masked_invalid(scores), cmap=plt.get_cmap("viridis").with_extremes(bad="white"))
    for r, c in zip(*np.nonzero(grid == WALL), strict=True):
        ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1.0, 1.0, color="0.25"))
    if outline_goal:
        goal_row, goal_col = goal_cell(grid)
        ax.add_patch(Rectangle((goal_col - 0.5, goal_row - 0.5), 1.0, 1.0, fill=False, edgecolor="tab:red", lw=2.5))
    for r, c, mean, count in zip(rows, cols, means, counts, strict=True):
        ax.text(c, r, f"{mean:.0f}\nn={count}", ha="center", va="center", fontsize=8, bbox=_LABEL_BOX)
    ax.set_xticks(range(grid.shape[1]))
    ax.set_yticks(range(grid.shape[0]))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    fig.colorbar(image, ax=ax, label="mean score")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
