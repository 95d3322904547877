"""The behaviour policies: SB3 SAC / TQC actors (RL Zoo) stored as .npz, run in numpy.

The network (see data/policies/README.md): two 256-unit ReLU layers, then a mean and a log-std
head (log-std clipped to [-20, 2]); actions are squashed by tanh. No observation normalisation.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imlectl.datasets.sources import dataset, local_folder
from imlectl.errors import ConfigError, DataError

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SB3's clamp
# The .npz keys, in network order: 2 hidden layers, then the mean and log-std heads.
WEIGHT_KEYS: tuple[str, ...] = (
    "latent_pi_0_weight",
    "latent_pi_0_bias",
    "latent_pi_2_weight",
    "latent_pi_2_bias",
    "mu_weight",
    "mu_bias",
    "log_std_weight",
    "log_std_bias",
)
# The named policy levels and the file prefix of each: TQC actors are expert level, SAC hopper medium.
LEVELS = {"expert": "tqc", "medium": "sac"}
POLICIES_DATASET = "policies"  # the name of the actors in data/sources.toml
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def default_policies_dir() -> Path:
    """The policies of the data folder: `$IMLECTL_DATA/policies`, else `data/policies` of the checkout."""
    return local_folder(dataset(POLICIES_DATASET))


def resolve_policy(env: str, policy: str, policies_dir: Path) -> tuple[Path, str]:
    """The file and dataset level of `--policy`: expert / medium (a file in `policies_dir`) or a .npz path.

    A path's level comes from its name as for the files in data/policies (tqc_* expert, sac_* medium), else
    "custom".
    """
    if policy in LEVELS:
        return Path(policies_dir) / f"{LEVELS[policy]}_{env}.npz", policy
    if not policy.endswith(".npz"):
        raise ConfigError(f"`policy` must be {', '.join(LEVELS)}, medium-expert or a .npz file, got {policy!r}")
    path = Path(policy)
    prefix = path.name.split("_", 1)[0]
    return path, next((level for level, p in LEVELS.items() if p == prefix), "custom")


@dataclass(frozen=True)
class Actor:
    """A tanh-squashed Gaussian MLP actor; weights in float64, layers as (weight (out, in), bias (out,))."""

    source: Path  # the .npz it was read from
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # the hidden layers, ReLU after each
    mu: tuple[np.ndarray, np.ndarray]
    log_std: tuple[np.ndarray, np.ndarray]

    @property
    def obs_dim(self) -> int:
        return int(self.layers[0][0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.mu[0].shape[0])

    def gaussian(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pre-tanh Gaussian's mean and clipped log-std, (..., act_dim) each, for obs (..., obs_dim)."""
        h = np.asarray(obs, dtype=np.float64)
        for weight, bias in self.layers:
            h = np.maximum(h @ weight.T + bias, 0.0)
        log_std = np.clip(h @ self.log_std[0].T + self.log_std[1], LOG_STD_MIN, LOG_STD_MAX)
        return h @ self.mu[0].T + self.mu[1], log_std

    def deterministic(self, obs: np.ndarray) -> np.ndarray:
        """tanh(mu): the policy's mode."""
        return np.tanh(self.gaussian(obs)[0])

    def sample(self, obs: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """tanh(mu + exp(log_std) * eps) for standard-normal `eps`, and its log-probability (...,).

        The log-probability is the Gaussian's at u = mu + std * eps minus sum log(1 - tanh(u)^2), computed
        exactly as 2 (log 2 - u - softplus(-2 u)) (rlkit and SB3 use log(1 - tanh(u)^2 + 1e-6)).
        """
        mu, log_std = self.gaussian(obs)
        u = mu + np.exp(log_std) * eps
        gaussian = -0.5 * np.square(eps) - log_std - _HALF_LOG_2PI
        log_det = 2.0 * (math.log(2.0) - u - np.logaddexp(0.0, -2.0 * u))
        return np.tanh(u), np.sum(gaussian - log_det, axis=-1)


def load_actor(path: Path) -> Actor:
    """Read and check a policies .npz; a missing or malformed file raises DataError naming it."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile):
        raise DataError(f"{path}: not a .npz file") from None
    missing = [key for key in WEIGHT_KEYS if key not in arrays]
    if missing:
        raise DataError(f"{path}: missing policy key(s) {', '.join(missing)}")
    w = {key: np.asarray(arrays[key]) for key in WEIGHT_KEYS}
    for key, value in w.items():
        ndim = 1 if key.endswith("_bias") else 2
        if value.ndim != ndim:
            raise DataError(f"{path}: {key!r} must be {ndim}-D, found shape {value.shape}")
    hidden0, hidden1, act = (w[key].shape[0] for key in ("latent_pi_0_bias", "latent_pi_2_bias", "mu_bias"))
    expected = {
        "latent_pi_0_weight": (hidden0, w["latent_pi_0_weight"].shape[1]),
        "latent_pi_2_weight": (hidden1, hidden0),
        "mu_weight": (act, hidden1),
        "log_std_weight": (act, hidden1),
        "log_std_bias": (act,),
    }
    for key, shape in expected.items():
        if w[key].shape != shape:
            raise DataError(f"{path}: {key!r} has shape {w[key].shape}, expected {shape}")
    for key, value in w.items():
        if not np.issubdtype(value.dtype, np.floating) or not np.isfinite(value).all():
            raise DataError(f"{path}: {key!r} must be finite floats")
    f = {key: value.astype(np.float64) for key, value in w.items()}
    return Actor(
        source=path,
        layers=(
            (f["latent_pi_0_weight"], f["latent_pi_0_bias"]),
            (f["latent_pi_2_weight"], f["latent_pi_2_bias"]),
        ),
        mu=(f["mu_weight"], f["mu_bias"]),
        log_std=(f["log_std_weight"], f["log_std_bias"]),
    )
