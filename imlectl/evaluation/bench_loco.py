"""The locomotion planning problem of `imlectl bench --task loco`: hopper-sized networks and real hopper states.

Networks: the loco-hopper (IMLE) and diffuser-loco-hopper presets' generator or denoiser, and their value
function, with random weights (latency does not depend on training; `imlectl eval --task hopper` plans with
trained ones, docs/locomotion.md). Dimensions are D4RL hopper's: observation 11, action 3. Problems: states of
gymnasium's Hopper-v5 (mujoco) after a few random actions from a seeded reset.
"""

from __future__ import annotations

import numpy as np
import torch

from imlectl.config import resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.registry import build_model
from imlectl.models.runtime import Runtime
from imlectl.models.value import ValueFunction
from imlectl.planners.base import PlanContext
from imlectl.planners.locomotion import (
    LocomotionDiffuserPlanner,
    LocomotionIMLEPlanner,
    check_locomotion_runtime,
    locomotion_planner,
)

HOPPER_DIMS = (11, 3)  # observation, action (D4RL hopper, gymnasium Hopper-v5)
LOCO_PRESETS = {"imle": ("loco-hopper", "imle"), "diffuser": ("diffuser-loco-hopper", "diffusion")}


def loco_planner(
    name: str, num_candidates: int, runtime: Runtime, seed: int
) -> LocomotionIMLEPlanner | LocomotionDiffuserPlanner:
    """Planner `name` (imle or diffuser) around random-weight hopper networks, run as `runtime` says."""
    if name not in LOCO_PRESETS:
        raise ConfigError(f"no locomotion planner {name!r}; bench `task` loco knows: {', '.join(LOCO_PRESETS)}")
    check_locomotion_runtime(name, runtime)
    preset, family = LOCO_PRESETS[name]
    config = resolve_preset(preset)
    obs, act = HOPPER_DIMS
    info = CheckpointInfo(
        run=config, family=family, env="random-weights", observation_dim=obs, transition_dim=obs + act,
        condition_dim=obs, normalizer=LimitsNormalizer(-np.ones(obs + act, np.float32), np.ones(obs + act, np.float32)),
        step=0, seed=seed, data_sha256="",
    )  # fmt: skip
    torch.manual_seed(seed)
    model = build_model(info).eval()
    value = ValueFunction(config.value, config.model, config.task.horizon, obs + act).eval()
    return locomotion_planner(name, model, value, info, num_candidates, runtime)


def hopper_contexts(count: int, seed: int, random_steps: int = 20) -> list[PlanContext]:
    """`count` Hopper-v5 states: seeded resets followed by `random_steps` random actions each."""
    import gymnasium

    env = gymnasium.make("Hopper-v5")
    rng = np.random.default_rng(seed)
    contexts = []
    for i in range(count):
        observation, _ = env.reset(seed=seed + i)
        for _ in range(random_steps):
            observation, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, HOPPER_DIMS[1]))
            if terminated or truncated:
                break
        contexts.append(PlanContext(np.asarray(observation, np.float32)[None]))
    env.close()
    return contexts
