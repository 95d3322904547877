"""A PNG of the maze with planned and executed paths of a few episodes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from imlectl.envs.maze2d import parse_layout  # noqa: E402
from imlectl.envs.maze2d.layouts import WALL  # noqa: E402

# Walls sit at cell + 1 in the world and the ball's body at (1.2, 1.2), so in qpos coordinates a cell
# (r, c) spans [r - 0.7, r + 0.3] x [c - 0.7, c + 0.3].
_CELL_LOW = -0.7


def plot_maze2d_episodes(maze: str, rollouts: dict[str, np.ndarray], out: Path, title: str, panels: int = 4) -> None:
    """Plot up to `panels` episodes side by side: walls, the plan (dashed), the executed path, start and target."""
    grid = parse_layout(maze)
    count = min(panels, len(rollouts["paths"]))
    fig, axes = plt.subplots(1, count, figsize=(3.2 * count, 3.4), squeeze=False)
    for episode, ax in enumerate(axes[0]):
        for r, c in zip(*np.nonzero(grid == WALL), strict=True):
            ax.add_patch(Rectangle((c + _CELL_LOW, r + _CELL_LOW), 1.0, 1.0, color="0.25"))
        plan, path = rollouts["plans"][episode], rollouts["paths"][episode]
        target = rollouts["targets"][episode]
        # horizontal axis = qpos[1] (column), vertical = qpos[0] (row), rows growing downwards as in the layout
        ax.plot(plan[:, 1], plan[:, 0], "--", color="tab:orange", lw=1.5, label="plan")
        ax.plot(path[:, 1], path[:, 0], "-", color="tab:blue", lw=1.2, label="executed")
        ax.plot(path[0, 1], path[0, 0], "o", color="tab:green", ms=7, label="start")
        ax.plot(target[1], target[0], "*", color="tab:red", ms=12, label="target")
        ax.set_xlim(_CELL_LOW, grid.shape[1] + _CELL_LOW)
        ax.set_ylim(grid.shape[0] + _CELL_LOW, _CELL_LOW)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"episode {episode}", fontsize=9)
    axes[0][0].legend(loc="lower left", fontsize=7, framealpha=0.9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
