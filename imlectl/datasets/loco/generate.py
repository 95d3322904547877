"""Generate a D4RL-style locomotion dataset by rolling out a behaviour policy in gymnasium's MuJoCo envs.

Follows D4RL's collection of its gym_mujoco_v2 datasets (hopper/walker2d/halfcheetah-{medium,expert}-v2):
stochastic actions tanh(mu + std * eps) from the behaviour policy, 1000-step episodes, `terminals` where the
env terminates, `timeouts` where the time limit truncates, and infos/qpos, infos/qvel, infos/action_log_probs.

Deviations from D4RL:
- gymnasium's `-v4` envs (mujoco bindings) instead of gym's `-v3` (mujoco-py): same observations and
  rewards, a different simulator build, so the bytes differ.
- The behaviour policies are RL Zoo's SAC and TQC actors (trained on -v3), not D4RL's own SAC agents.
- One `numpy.random.default_rng(seed)` draws the action noise (in blocks of PROGRESS_EVERY steps) and the
  seed of each episode's `env.reset(seed=...)`.
- The log-probability's tanh correction is exact (D4RL's rlkit adds 1e-6 inside the log).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from imlectl.artifacts import check_output, file_sha256
from imlectl.datasets.d4rl.schema import TRAJECTORIES_KIND, write_raw_artifact
from imlectl.datasets.loco.policy import Actor, load_actor, resolve_policy
from imlectl.errors import ConfigError, DataError

logger = logging.getLogger(__name__)

ENV_IDS = {"halfcheetah": "HalfCheetah-v4", "hopper": "Hopper-v4", "walker2d": "Walker2d-v4"}
PROGRESS_EVERY = 10_000  # steps between progress callbacks
MIXES = {"medium-expert": ("medium", "expert")}  # D4RL's medium-expert: the medium dataset, then the expert one


def check_env(env: str) -> str:
    """The gymnasium id of env family `env`, or ConfigError listing the known families."""
    if env not in ENV_IDS:
        raise ConfigError(f"unknown locomotion env {env!r}; known: {', '.join(ENV_IDS)}")
    return ENV_IDS[env]


def make_env(env: str) -> gym.Env:
    """gymnasium `<Env>-v4` with its 1000-step limit, without two warnings about gymnasium's own files: the
    "-v4 is out of date" DeprecationWarning and MuJoCo's `settotalmass` deprecation (HalfCheetah's XML), which
    MuJoCo would write to MUJOCO_LOG.TXT in the current directory. Other MuJoCo warnings are logged."""
    env_id = check_env(env)
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_log_mujoco_warning)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings(
                "ignore", message=r".*The environment \w+-v4 is out of date", category=DeprecationWarning
            )
            return gym.make(env_id)
    finally:
        mujoco.set_mju_user_warning(previous)


def _log_mujoco_warning(message: str) -> None:
    if "'settotalmass' is deprecated" not in message:
        logger.warning("MuJoCo: %s", message)


def check_steps(steps: int) -> None:
    """ConfigError unless `steps` is positive."""
    if steps <= 0:
        raise ConfigError(f"`steps` must be > 0, got {steps}")


def _episode_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(2**31))


def generate_loco(
    env: str, actor: Actor, steps: int, seed: int, progress: Callable[[int], None] | None = None
) -> dict[str, np.ndarray]:
    """Roll out `actor`'s stochastic policy for exactly `steps` steps; return D4RL-keyed arrays.

    Shapes: observations and next_observations (N, obs_dim), actions (N, act_dim), rewards, terminals,
    timeouts, infos/action_log_probs (N,), infos/qpos (N, nq), infos/qvel (N, nv), the state each row's
    observation was taken in. A trailing unfinished episode has neither flag. `progress(n)` gets the steps
    done since its previous call.
    """
    check_steps(steps)
    sim = make_env(env)
    obs_dim, act_dim = sim.observation_space.shape[0], sim.action_space.shape[0]
    if (actor.obs_dim, actor.act_dim) != (obs_dim, act_dim):
        raise DataError(
            f"{actor.source}: policy has observation/action dims {actor.obs_dim}/{actor.act_dim}, "
            f"{sim.spec.id} needs {obs_dim}/{act_dim}"
        )
    data = sim.unwrapped.data
    out = {
        "observations": np.empty((steps, obs_dim), dtype=np.float32),
        "next_observations": np.empty((steps, obs_dim), dtype=np.float32),
        "actions": np.empty((steps, act_dim), dtype=np.float32),
        "rewards": np.empty(steps, dtype=np.float32),
        "terminals": np.zeros(steps, dtype=bool),
        "timeouts": np.zeros(steps, dtype=bool),
        "infos/qpos": np.empty((steps, data.qpos.size), dtype=np.float32),
        "infos/qvel": np.empty((steps, data.qvel.size), dtype=np.float32),
        "infos/action_log_probs": np.empty(steps, dtype=np.float32),
    }
    rng = np.random.default_rng(seed)
    obs, _ = sim.reset(seed=_episode_seed(rng))
    for start in range(0, steps, PROGRESS_EVERY):
        stop = min(start + PROGRESS_EVERY, steps)
        noise = rng.standard_normal((stop - start, act_dim))
        for i in range(start, stop):
            out["observations"][i] = obs
            out["infos/qpos"][i] = data.qpos
            out["infos/qvel"][i] = data.qvel
            action, log_prob = actor.sample(obs, noise[i - start])
            obs, reward, terminated, truncated, _ = sim.step(action)
            out["actions"][i] = action
            out["infos/action_log_probs"][i] = log_prob
            out["next_observations"][i] = obs
            out["rewards"][i] = reward
            out["terminals"][i] = terminated
            out["timeouts"][i] = truncated
            if terminated or truncated:
                obs, _ = sim.reset(seed=_episode_seed(rng))
        if progress is not None:
            progress(stop - start)
    sim.close()
    return out


def write_loco_dataset(
    out: Path,
    env: str,
    policy: str,
    policies_dir: Path,
    steps: int,
    seed: int,
    progress: Callable[[int], None] | None = None,
) -> Path:
    """Generate a dataset with `policy` (expert, medium, medium-expert or a .npz path); write it as a raw artifact.

    medium-expert is D4RL's: the medium dataset of `steps` steps followed by the expert one, each drawn with
    `seed` (so its halves equal the medium and expert datasets of that seed), the medium half's unfinished last
    episode ended by a timeout so that no window spans the two policies.
    """
    env_id = check_env(env)
    check_steps(steps)
    check_output(out, TRAJECTORIES_KIND)
    parts = [resolve_policy(env, name, policies_dir) for name in MIXES.get(policy, (policy,))]
    level = policy if policy in MIXES else parts[0][1]
    halves = [generate_loco(env, load_actor(path), steps, seed, progress) for path, _ in parts]
    for half in halves[:-1]:
        half["timeouts"][-1] |= not half["terminals"][-1]
    arrays = {key: np.concatenate([half[key] for half in halves]) for key in halves[0]}
    digests = [file_sha256(path) for path, _ in parts]
    config = {
        "env": f"{env}-{level}-v2",
        "gym_env": env_id,
        "policy": "+".join(path.name for path, _ in parts),
        "policy_sha256": "+".join(digests),
        "steps": steps * len(parts),
        "seed": seed,
        "source": "generated",
    }
    inputs = [{"path": str(path), "sha256": digest} for (path, _), digest in zip(parts, digests, strict=True)]
    return write_raw_artifact(out, arrays, stage="data generate loco", config=config, inputs=inputs)
