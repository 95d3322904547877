"""Generate a Maze2D dataset the way D4RL made maze2d-*-v1: a noisy waypoint controller, targets resampled.

Follows D4RL (Farama-Foundation/D4RL) `scripts/generation/generate_maze2d_datasets.py` with `--noisy`,
then `scripts/generation/relabel_maze2d_rewards.py --relabel_type sparse`; the environment is
`d4rl/pointmaze/maze_model.py` (imlectl.envs.maze2d) and the controller
`d4rl/pointmaze/waypoint_controller.py` (imlectl.datasets.maze2d.controller).

Deviations from D4RL:
- One `numpy.random.default_rng(seed)` drives targets, resets, waypoint jitter and action noise, so the
  bytes differ from the official files (D4RL mixes gym's np_random with numpy's global RNG). The action
  noise is drawn in blocks of 10,000 steps rather than one draw per step (same distribution, faster).
- The done flags, which D4RL's script stores as `terminals`, are stored as `timeouts`, and `terminals` is
  all False: a new target is not a terminal state (the ball goes on), so offline RL must not cut returns.
- Arrays are preallocated instead of appended to Python lists.
Kept as in the relabel script: rewards are 1 where the *recorded observation* is within 0.5 of the
maze's fixed G cell (the evaluation target), not of the per-step target in `infos/goal`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from imlectl.artifacts import check_output
from imlectl.datasets.d4rl.schema import TRAJECTORIES_KIND, write_raw_artifact
from imlectl.datasets.maze2d.controller import WaypointController
from imlectl.envs.maze2d.env import Maze2DEnv
from imlectl.envs.maze2d.layouts import DATASET_STEPS, check_maze, env_name, goal_cell, parse_layout
from imlectl.errors import ConfigError

ACTION_NOISE = 0.5  # std of the Gaussian added to the controller's action before clipping
REWARD_RADIUS = 0.5  # sparse reward radius of the relabel script
PROGRESS_EVERY = 10_000  # steps between progress callbacks (D4RL prints at the same interval)


def generate_maze2d(
    maze: str, steps: int | None, seed: int, progress: Callable[[int], None] | None = None
) -> dict[str, np.ndarray]:
    """Roll out the noisy controller for `steps` (default: D4RL's size) steps; return D4RL-keyed arrays.

    Shapes: observations (N, 4), actions (N, 2), rewards (N,), terminals (N,), timeouts (N,),
    infos/goal (N, 2), infos/qpos (N, 2), infos/qvel (N, 2). `progress(n)` gets the steps done since its
    previous call.
    """
    check_maze(maze)
    count = DATASET_STEPS[maze] if steps is None else int(steps)
    if count <= 0:
        raise ConfigError(f"`steps` must be > 0, got {count}")
    rng = np.random.default_rng(seed)
    env = Maze2DEnv(maze)
    controller = WaypointController(maze, rng)
    observations = np.empty((count, 4), dtype=np.float32)
    states = np.empty((count, 4), dtype=np.float32)  # the simulator's true [qpos, qvel] per row
    actions = np.empty((count, 2), dtype=np.float32)
    goals = np.empty((count, 2), dtype=np.float32)
    dones = np.zeros(count, dtype=bool)

    env.set_target(rng)
    s = current = env.reset(rng)
    target = env.target
    ts, limit = 0, env.max_episode_steps
    for start in range(0, count, PROGRESS_EVERY):
        stop = min(start + PROGRESS_EVERY, count)
        noise = rng.standard_normal((stop - start, 2)) * ACTION_NOISE
        for i in range(start, stop):
            act, done = controller.get_action(s[:2], s[2:], target)
            act = np.clip(act + noise[i - start], -1.0, 1.0)
            if ts >= limit:
                done = True
            observations[i] = s
            states[i] = current
            actions[i] = act
            goals[i] = target
            dones[i] = done
            current, _ = env.step(act)
            ts += 1
            if done:
                # D4RL keeps the stale `s` after a done step: the next row repeats this observation
                # (infos/qpos and infos/qvel record the true state).
                env.set_target(rng)
                target = env.target
                ts = 0
            else:
                s = current
        if progress is not None:
            progress(stop - start)

    goal = np.asarray(goal_cell(parse_layout(maze)), dtype=np.float32)
    rewards = (np.linalg.norm(observations[:, :2] - goal, axis=1) <= REWARD_RADIUS).astype(np.float32)
    return {
        "observations": observations,
        "actions": actions,
        "rewards": rewards,
        "terminals": np.zeros(count, dtype=bool),
        "timeouts": dones,
        "infos/goal": goals,
        "infos/qpos": np.ascontiguousarray(states[:, :2]),
        "infos/qvel": np.ascontiguousarray(states[:, 2:]),
    }


def write_maze2d_dataset(
    out: Path, maze: str, steps: int | None, seed: int, progress: Callable[[int], None] | None = None
) -> Path:
    """Generate a Maze2D dataset and write it as a raw trajectories artifact at `out`."""
    check_output(out, TRAJECTORIES_KIND)
    arrays = generate_maze2d(maze, steps, seed, progress)
    config = {
        "env": env_name(maze),
        "maze": maze,
        "steps": len(arrays["observations"]),
        "seed": seed,
        "source": "generated",
    }
    return write_raw_artifact(out, arrays, stage="data generate maze2d", config=config)
