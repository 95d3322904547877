"""The D4RL Maze2D point-mass environment (maze2d-*-v1) on the `mujoco` Python bindings.

Follows D4RL (Farama-Foundation/D4RL) `d4rl/pointmaze/maze_model.py`: `point_maze(maze_str)` builds the
MJCF and `MazeEnv` gives step, reset_model, set_target and the sparse reward. Coordinates are grid units:
qpos = (row, col) offsets of the ball, whose body sits at (1.2, 1.2) while the wall of cell (r, c) is centred
at (r + 1, c + 1); so the centre of cell (r, c) is at qpos (r - 0.2, c - 0.2), and a free cell's reachable
area is that centre +- 0.4 (half a cell minus the ball radius 0.1).

Deviations from D4RL:
- The compiler attribute `coordinate="local"` is dropped: mujoco >= 3 rejects it and local is its only mode.
  Textures, materials, the skybox and the visual block are omitted (rendering only, no effect on physics).
- Randomness comes from an explicit `numpy.random.Generator`, not gym's `np_random`, so the streams differ.
- D4RL's clip_velocity calls `set_state`, which also runs `mj_forward`; we clip qvel in place before
  `mj_step`, which recomputes the same forward quantities itself.
- The target-site marker D4RL moves every step is not updated (rendering only).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from imlectl.envs.maze2d.layouts import MAX_EPISODE_STEPS, WALL, free_cells, goal_cell, parse_layout

_VELOCITY_LIMIT = 5.0  # D4RL clip_velocity: qvel in [-5, 5] before each step
_REWARD_RADIUS = 0.5  # sparse reward when ||qpos - target|| <= 0.5
_RESET_NOISE = 0.1  # reset / set_target position noise U(-0.1, 0.1); reset velocity N(0, 0.1^2)


def maze_mjcf(grid: np.ndarray) -> str:
    """D4RL's `point_maze` MJCF for a (rows, cols) layout grid."""
    walls = "\n".join(
        f'    <geom name="wall_{w}_{h}" type="box" pos="{w + 1.0} {h + 1.0} 0" size="0.5 0.5 0.2" conaffinity="1"/>'
        for w, h in zip(*np.nonzero(grid == WALL), strict=True)
    )
    return f"""<mujoco model="point_maze">
  <compiler inertiafromgeom="true" angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" iterations="20" integrator="Euler"/>
  <default>
    <joint damping="1" limited="false"/>
    <geom friction=".5 .1 .1" density="1000" margin="0.002" condim="1" contype="2" conaffinity="1"/>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="40 40 0.25" pos="0 0 -0.1" contype="1" conaffinity="0"/>
    <body name="particle" pos="1.2 1.2 0">
      <geom name="particle_geom" type="sphere" size="0.1" contype="1"/>
      <site name="particle_site" pos="0 0 0" size="0.2"/>
      <joint name="ball_x" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="ball_y" type="slide" pos="0 0 0" axis="0 1 0"/>
    </body>
    <site name="target_site" pos="0 0 0" size="0.2"/>
{walls}
  </worldbody>
  <actuator>
    <motor joint="ball_x" ctrlrange="-1 1" ctrllimited="true" gear="100"/>
    <motor joint="ball_y" ctrlrange="-1 1" ctrllimited="true" gear="100"/>
  </actuator>
</mujoco>
"""


class Maze2DEnv:
    """One Maze2D point mass. Observation (4,) = [qpos (2), qvel (2)]; action (2,) in [-1, 1]; no termination."""

    observation_dim = 4
    action_dim = 2

    def __init__(self, maze: str) -> None:
        self._maze = maze
        self._grid = parse_layout(maze)
        self._cells = np.asarray(free_cells(self._grid), dtype=np.float64)
        self._model = mujoco.MjModel.from_xml_string(maze_mjcf(self._grid))
        self._data = mujoco.MjData(self._model)
        mujoco.mj_forward(self._model, self._data)
        # D4RL: the target starts at goal_locations[0], without noise.
        self.set_target(target=np.asarray(goal_cell(self._grid), dtype=np.float64))

    @property
    def maze(self) -> str:
        return self._maze

    @property
    def grid(self) -> np.ndarray:
        """The layout grid (rows, cols) of WALL / EMPTY / GOAL codes."""
        return self._grid.copy()

    @property
    def target(self) -> np.ndarray:
        """The current target (2,) in qpos coordinates."""
        return self._target.copy()

    @property
    def max_episode_steps(self) -> int:
        return MAX_EPISODE_STEPS[self._maze]

    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    def _random_cell(self, rng: np.random.Generator) -> np.ndarray:
        """A uniformly drawn free cell plus U(-0.1, 0.1) per coordinate (D4RL reset_model / set_target)."""
        cell = self._cells[rng.integers(len(self._cells))]
        return cell + rng.uniform(-_RESET_NOISE, _RESET_NOISE, size=2)

    def set_target(self, rng: np.random.Generator | None = None, target: np.ndarray | None = None) -> None:
        """Set the target to `target`, or (D4RL set_target) to a random free cell + U(-0.1, 0.1)."""
        if target is None:
            if rng is None:
                raise ValueError("set_target needs a target or an rng to draw one")
            target = self._random_cell(rng)
        self._target = np.array(target, dtype=np.float64).reshape(2)
        self._target_x, self._target_y = float(self._target[0]), float(self._target[1])

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """D4RL reset_model: a random free cell + U(-0.1, 0.1), velocity N(0, 0.1^2); the target is kept."""
        qpos = self._random_cell(rng)
        qvel = rng.standard_normal(2) * _RESET_NOISE
        mujoco.mj_resetData(self._model, self._data)
        self.set_state(qpos, qvel)
        return self.observation()

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Set position and velocity (each (2,)) and recompute derived quantities."""
        self._data.qpos[:] = qpos
        self._data.qvel[:] = qvel
        mujoco.mj_forward(self._model, self._data)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (qpos (2,), qvel (2,))."""
        return self._data.qpos.copy(), self._data.qvel.copy()

    def observation(self) -> np.ndarray:
        """[qpos, qvel] as float64 (4,)."""
        return np.concatenate((self._data.qpos, self._data.qvel))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        """D4RL step: clip the action to [-1, 1] and qvel to [-5, 5], one mj_step; return (obs, sparse reward)."""
        data = self._data
        np.clip(action, -1.0, 1.0, out=data.ctrl)
        np.clip(data.qvel, -_VELOCITY_LIMIT, _VELOCITY_LIMIT, out=data.qvel)
        mujoco.mj_step(self._model, data)
        qpos = data.qpos
        dx = qpos[0] - self._target_x
        dy = qpos[1] - self._target_y
        reward = 1.0 if math.sqrt(dx * dx + dy * dy) <= _REWARD_RADIUS else 0.0
        return np.concatenate((qpos, data.qvel)), reward
