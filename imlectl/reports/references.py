"""Published Maze2D normalised scores (paper Table III; Diffuser's from janner2022diffuser)."""

from __future__ import annotations

from typing import Final

# (task, multi_task) -> (Diffuser, paper's IMLE)
MAZE2D_PUBLISHED: Final[dict[tuple[str, bool], tuple[float, float]]] = {
    ("maze2d-umaze", False): (113.9, 124.8),
    ("maze2d-medium", False): (121.5, 117.3),
    ("maze2d-large", False): (123.0, 129.2),
    ("maze2d-umaze", True): (128.9, 132.3),
    ("maze2d-medium", True): (127.2, 127.8),
    ("maze2d-large", True): (132.1, 137.1),
}
