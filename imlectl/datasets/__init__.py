"""Sources -> artifacts: D4RL files, Maze2D generation, windowing and normalisation."""
