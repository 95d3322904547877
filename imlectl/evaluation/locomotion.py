"""D4RL locomotion evaluation: score-ranked MPC in gymnasium's MuJoCo envs (paper IV-D, Table I protocol).

Each episode resets `<Env>-v4` (seed drawn from (seed, episode)), then at every step plans K candidates
from the current observation, executes the first action of the best one (clipped to the action space),
and replans, until the env terminates or `max_steps` (D4RL: 1000) pass. The return is the sum of rewards;
the score is D4RL's normalised score (imlectl/datasets/loco/scores.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imlectl.datasets.loco import make_env, normalized_score
from imlectl.evaluation.artifact import LATENCY_FILE, plan_stages, stage_columns, write_evaluation
from imlectl.evaluation.kinds import LOCOMOTION_EVALUATION_KIND, LOCOMOTION_EVALUATION_SCHEMA_VERSION
from imlectl.evaluation.summaries import LocomotionSummary, episode_statistics
from imlectl.planners.base import Plan, PlanContext, Planner

EPISODE_STEPS = 1000  # D4RL's locomotion episode length (the envs' time limit)
WARMUP_PLANS = 3  # untimed plans before the first episode
WARMUP_STREAM = 2**31  # seed-sequence key of the warm-up reset, apart from every episode's (seed, i)


@dataclass(frozen=True)
class LocomotionEpisode:
    episode: int
    total_return: float
    score: float
    steps: int
    terminated: bool  # the env ended the episode (the hopper fell) before max_steps
    first_plan: Plan
    plan_ms: np.ndarray  # (steps, 4) generate, refine, select, total ms of every plan
    path: np.ndarray  # (steps + 1, O) observations


def episode_seed(seed: int, episode: int) -> int:
    """The env reset seed of episode `episode` under `seed`."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def run_episode(
    env: Any, planner: Planner, seed: int, max_steps: int, generator: torch.Generator, tick: Callable[[], None]
) -> tuple[float, bool, Plan, np.ndarray, np.ndarray]:
    """One MPC episode; returns (return, terminated, first plan, per-plan ms (T, 4), observations (T + 1, O))."""
    obs, _ = env.reset(seed=seed)
    obs_dim = len(obs)
    low, high = env.action_space.low, env.action_space.high
    path, timings, first, total = [obs], [], None, 0.0
    terminated = False
    for _ in range(max_steps):
        plan = planner.plan(PlanContext(np.asarray(obs, np.float32)[None]), generator=generator)
        if first is None:
            first = plan
        timings.append(plan_stages(plan.timings))
        action = np.clip(plan.trajectory[0, 0, obs_dim:], low, high)
        obs, reward, terminated, truncated, _ = env.step(action)
        path.append(obs)
        total += float(reward)
        tick()
        if terminated or truncated:
            break
    assert first is not None
    return total, bool(terminated), first, np.asarray(timings), np.asarray(path, np.float32)


def evaluate_locomotion(
    planner: Planner,
    env_family: str,
    episodes: int,
    seed: int,
    max_steps: int = EPISODE_STEPS,
    progress: Callable[[int], None] | None = None,
    only: Sequence[int] | None = None,
) -> list[LocomotionEpisode]:
    """Run `episodes` seeded MPC episodes of `env_family` (hopper, walker2d, halfcheetah), in episode order.

    `progress(n)` is told every env step, and the steps an early termination skipped. `only`: run just these
    episodes, in this order, after the same warm-up (a worker's share, workers.py); every reset is seeded, so
    an episode does not depend on the ones run before it.
    """
    env = make_env(env_family)
    obs, _ = env.reset(seed=episode_seed(seed, WARMUP_STREAM))
    for _ in range(WARMUP_PLANS):
        planner.plan(PlanContext(np.asarray(obs, np.float32)[None]))
    advance = progress or (lambda n: None)
    results = []
    for i in range(episodes) if only is None else only:
        generator = torch.Generator().manual_seed(episode_seed(seed, i))
        total, terminated, first, timings, path = run_episode(
            env, planner, episode_seed(seed, i), max_steps, generator, lambda: advance(1)
        )
        advance(max_steps - len(timings))
        score = normalized_score(env_family, total)
        results.append(LocomotionEpisode(i, total, score, len(timings), terminated, first, timings, path))
    env.close()
    return results


def write_locomotion_evaluation(
    out: Path, results: list[LocomotionEpisode], config: dict[str, Any], inputs: list[dict[str, str]]
) -> LocomotionSummary:
    """Write the `locomotion-evaluation` artifact atomically (docs/artifacts.md); returns its summary."""
    plan_ms = np.concatenate([r.plan_ms for r in results])
    summary = LocomotionSummary(
        task=config["task"],
        planner=config["planner"],
        **episode_statistics(
            np.array([r.score for r in results]), np.array([r.total_return for r in results]), plan_ms[:, 3]
        ),
        steps_mean=float(np.mean([r.steps for r in results])),
        plans=len(plan_ms),
        threads=config["threads"],
    )
    offsets = np.cumsum([0] + [len(r.path) for r in results])
    episodes = {
        "episode": [r.episode for r in results],
        "return": [r.total_return for r in results],
        "score": [r.score for r in results],
        "steps": [r.steps for r in results],
        "terminated": [r.terminated for r in results],
    }
    latency = {
        "episode": np.concatenate([np.full(r.steps, r.episode) for r in results]),
        "step": np.concatenate([np.arange(r.steps) for r in results]),
        **stage_columns(plan_ms),
    }
    write_evaluation(
        out,
        (LOCOMOTION_EVALUATION_KIND, LOCOMOTION_EVALUATION_SCHEMA_VERSION),
        config,
        summary,
        inputs,
        tables={"episodes.parquet": episodes, LATENCY_FILE: latency},
        rollouts={
            "plans": np.stack([r.first_plan.trajectory[0] for r in results]).astype(np.float32),
            "candidates": np.stack([r.first_plan.candidates[0] for r in results]).astype(np.float32),
            "observations": np.concatenate([r.path for r in results]),
            "episode_offsets": offsets.astype(np.int64),
        },
    )
    return summary
