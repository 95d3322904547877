"""D4RL Maze2D evaluation, open loop, as in Diffuser (janner2022diffuser, `scripts/plan_maze2d.py`).

Each episode: reset the ball at a random free cell (D4RL noise), keep the target at the G cell (or draw
a random one with multi_task), plan once from the start to the goal, then track the plan for the
episode length with `a = wp[:2] - s[:2] + (wp[2:] - s[2:])`, wp the next planned observation (past the
plan's end: its last position at zero velocity). The return is the sum of sparse rewards; the score is
D4RL's normalised score.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from imlectl.envs.maze2d import Maze2DEnv, normalized_score
from imlectl.planners.base import Plan, PlanContext, Planner

WARMUP_PLANS = 3  # untimed plans before the first episode, so latency excludes one-off start-up costs
WARMUP_STREAM = 2**31  # seed-sequence key of the warm-up draws, apart from every episode's (seed, i)


@dataclass(frozen=True)
class EpisodeResult:
    episode: int
    start: np.ndarray  # (4,) first observation
    target: np.ndarray  # (2,)
    total_return: float
    score: float
    plan: Plan
    path: np.ndarray  # (T + 1, 4) executed observations


def track_waypoint(state: np.ndarray, waypoint: np.ndarray) -> np.ndarray:
    """Diffuser's Maze2D tracker: position error plus velocity error."""
    return waypoint[:2] - state[:2] + (waypoint[2:4] - state[2:4])


def run_episode(
    env: Maze2DEnv, planner: Planner, rng: np.random.Generator, generator: torch.Generator, multi_task: bool
) -> tuple[Plan, np.ndarray, float]:
    """One open-loop episode; returns (plan, executed observations, return)."""
    if multi_task:
        env.set_target(rng)
    obs = env.reset(rng)
    goal = np.concatenate([env.target, np.zeros(2)]).astype(np.float32)
    plan = planner.plan(PlanContext(obs[None].astype(np.float32), goal[None]), generator=generator)
    sequence = plan.trajectory[0, :, :4]
    path = np.empty((env.max_episode_steps + 1, 4))
    path[0] = obs
    total = 0.0
    for t in range(env.max_episode_steps):
        if t < len(sequence) - 1:
            waypoint = sequence[t + 1]
        else:
            waypoint = np.concatenate([sequence[-1, :2], np.zeros(2)])
        obs, reward = env.step(track_waypoint(obs, waypoint))
        path[t + 1] = obs
        total += reward
    return plan, path, total


def evaluate_maze2d(
    planner: Planner,
    maze: str,
    episodes: int,
    seed: int,
    multi_task: bool = False,
    progress: Callable[[int], None] | None = None,
    only: Sequence[int] | None = None,
) -> list[EpisodeResult]:
    """Run `episodes` seeded episodes (episode i uses seed (seed, i)); results in episode order.

    `only`: run just these of them, in this order, after the same warm-up (a worker's share, workers.py).
    """
    env = Maze2DEnv(maze)
    warm_rng = np.random.default_rng([seed, WARMUP_STREAM])
    for _ in range(WARMUP_PLANS):
        obs = env.reset(warm_rng)
        goal = np.concatenate([env.target, np.zeros(2)]).astype(np.float32)
        planner.plan(PlanContext(obs[None].astype(np.float32), goal[None]))
    results = []
    for episode in range(episodes) if only is None else only:
        env = Maze2DEnv(maze)
        rng = np.random.default_rng([seed, episode])
        generator = torch.Generator().manual_seed(seed * 1_000_003 + episode)
        planner.reset()
        plan, path, total = run_episode(env, planner, rng, generator, multi_task)
        score = normalized_score(maze, total)
        results.append(EpisodeResult(episode, path[0], env.target.copy(), total, score, plan, path))
        if progress:
            progress(1)
    return results
