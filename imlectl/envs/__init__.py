"""Simulated environments (D4RL Maze2D on raw mujoco)."""
