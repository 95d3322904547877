"""Maze2D datasets generated as D4RL did: the waypoint controller and the generator."""

from imlectl.datasets.maze2d.controller import WaypointController, grid_path
from imlectl.datasets.maze2d.generate import generate_maze2d, write_maze2d_dataset

__all__ = ["WaypointController", "generate_maze2d", "grid_path", "write_maze2d_dataset"]
