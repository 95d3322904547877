"""The locomotion planning problem of `imlectl bench --task loco`: hopper-sized networks and real hopper states.

Networks: the loco-hopper (IMLE) and diffuser-loco-hopper presets' generator or denoiser, and their value
function, with random weights (latency does not depend on training; `imlectl eval --task hopper` plans with
trained ones, docs/locomotion.md). Dimensions are D4RL hopper's: observation 11, action 3. Problems: states of
gymnasium's Hopper-v5 (mujoco) after a few random actions from a seeded reset.

dtype int8 (the imle planner): both networks on their int8 graphs (imlectl/planners/locomotion.py
`int8_networks`), calibrated on inputs drawn as a plan draws them: CALIBRATION_STATES other Hopper-v5 states
(resets seed + CALIBRATION_RESETS + i, not the timed problems' seed + i), each with CALIBRATION_LATENTS latents
from the generator's prior; quantized once per process and seed, for every K.
"""

from __future__ import annotations

import functools
from typing import Final

import numpy as np
import torch

from imlectl.config import resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.imle import IMLEGenerator
from imlectl.models.precision import INT8
from imlectl.models.registry import build_model
from imlectl.models.runtime import Runtime
from imlectl.models.value import ValueFunction
from imlectl.planners.base import PlanContext
from imlectl.planners.int8 import Calibration
from imlectl.planners.locomotion import (
    Int8Networks,
    LocomotionDiffuserPlanner,
    LocomotionIMLEPlanner,
    check_locomotion_runtime,
    int8_networks,
    locomotion_planner,
)
from imlectl.planners.onnx_runtime import INPUT_CONDITION, INPUT_LATENTS

HOPPER_DIMS = (11, 3)  # observation, action (D4RL hopper, gymnasium Hopper-v5)
LOCO_PRESETS = {"imle": ("loco-hopper", "imle"), "diffuser": ("diffuser-loco-hopper", "diffusion")}
CALIBRATION_STATES: Final = 32  # Hopper-v5 states the int8 networks are calibrated on
CALIBRATION_LATENTS: Final = 8  # latents per state: 256 calibration rows, as many as the windows' default
CALIBRATION_RESETS: Final = 1_000_000  # their resets' seed offset, past the timed problems' (seed + i)


def loco_planner(
    name: str, num_candidates: int, runtime: Runtime, seed: int
) -> LocomotionIMLEPlanner | LocomotionDiffuserPlanner:
    """Planner `name` (imle or diffuser) around random-weight hopper networks, run as `runtime` says."""
    if name not in LOCO_PRESETS:
        raise ConfigError(f"no locomotion planner {name!r}; bench `task` loco knows: {', '.join(LOCO_PRESETS)}")
    int8 = runtime.dtype == INT8
    check_locomotion_runtime(name, runtime, calibrated=int8)
    if int8:
        model, value, info, networks = hopper_int8_networks(seed)
        return LocomotionIMLEPlanner(model, value, info, num_candidates, int8=networks)
    return locomotion_planner(name, *_hopper_networks(name, seed), num_candidates, runtime)


@functools.cache
def hopper_int8_networks(seed: int) -> tuple[IMLEGenerator, ValueFunction, CheckpointInfo, Int8Networks]:
    """The imle planner's random-weight hopper networks and their int8 graphs (`hopper_calibration`); once per
    process and seed."""
    model, value, info = _hopper_networks("imle", seed)
    return model, value, info, int8_networks(model, value, hopper_calibration(model, info, seed))


def hopper_calibration(model: IMLEGenerator, info: CheckpointInfo, seed: int) -> Calibration:
    """CALIBRATION_STATES Hopper-v5 states (normalised), each with CALIBRATION_LATENTS latents from `seed`."""
    resets = seed + CALIBRATION_RESETS
    states = np.concatenate([ctx.observation for ctx in hopper_contexts(CALIBRATION_STATES, resets)])
    conditions = info.normalizer.sliced(0, info.observation_dim).normalize(states)
    latents = model.sample_latents(CALIBRATION_STATES * CALIBRATION_LATENTS, torch.Generator().manual_seed(seed))
    inputs = {INPUT_LATENTS: latents.numpy(), INPUT_CONDITION: np.repeat(conditions, CALIBRATION_LATENTS, axis=0)}
    record = {"method": "MinMax", "rows": len(latents), "seed": seed, "latents": "standard normal"}
    source = f"Hopper-v5 states: resets {resets} + i (i < {CALIBRATION_STATES}), {CALIBRATION_LATENTS} latents each"
    return Calibration(inputs, record | {"source": source})


def _hopper_networks(name: str, seed: int) -> tuple[torch.nn.Module, ValueFunction, CheckpointInfo]:
    """Planner `name`'s generator or denoiser and value function, random weights from `seed`, and their facts."""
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
    return model, value, info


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
