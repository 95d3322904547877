"""Per-sample loss weights from returns: the paper's reward-weighted IMLE (section IV-B).

- exponential (Boltzmann, after AWR, Peng et al. 2019): `w = exp((r - median(r)) / (beta * MAD(r)))`,
  clipped to [0.1, 3.0] by default as in the paper's code;
- linear: `w = (r - min(r)) / (max(r) - min(r))`;
- none: `w = 1`.

Deviations (degenerate inputs the paper does not discuss): when MAD(r) = 0 (more than half the returns
are equal, e.g. many perfectly safe windows) the scale falls back to the mean absolute deviation from
the median; when that is 0 too, or max = min for the linear scheme, every weight is 1. The scale used is
reported in `WeightResult`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from imlectl.errors import ConfigError, DataError

logger = logging.getLogger(__name__)

Scheme = Literal["exp", "linear", "none"]
SCHEMES: Final[tuple[str, ...]] = ("exp", "linear", "none")
DEFAULT_BETA: Final[float] = 1.0  # temperature of the exponential weights
DEFAULT_EXP_CLIP: Final[tuple[float, float]] = (0.1, 3.0)  # paper's code


@dataclass(frozen=True)
class WeightConfig:
    scheme: str = "exp"  # "exp", "linear" or "none"
    beta: float = DEFAULT_BETA  # temperature of "exp": larger -> flatter weights
    clip: tuple[float, float] | None = DEFAULT_EXP_CLIP  # [low, high] bounds applied last; None: no clipping

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"`scheme` must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")
        if not self.beta > 0:
            raise ConfigError(f"`beta` must be > 0, got {self.beta}")
        if self.clip is not None and not 0 <= self.clip[0] <= self.clip[1]:
            raise ConfigError(f"`clip` needs 0 <= LO <= HI, got {self.clip[0]} {self.clip[1]}")


@dataclass(frozen=True)
class WeightResult:
    weights: np.ndarray  # (N,) float64
    median: float  # median of the returns
    scale: float  # the exponential scheme's denominator beta * spread (nan for the other schemes)
    spread: str  # which spread made the scale: "mad", "mean-abs-dev" or "none"


def exponential_weights(returns: np.ndarray, beta: float) -> tuple[np.ndarray, float, float, str]:
    """Unclipped exp((r - median) / (beta * MAD)); returns (weights, median, scale, spread name)."""
    median = float(np.median(returns))
    deviation = np.abs(returns - median)
    spread, name = float(np.median(deviation)), "mad"
    if spread == 0.0:
        spread, name = float(deviation.mean()), "mean-abs-dev"
        logger.info("MAD of the returns is 0; scaling by the mean absolute deviation (%g)", spread)
    if spread == 0.0:
        return np.ones_like(returns), median, float("nan"), "none"
    scale = beta * spread
    return np.exp((returns - median) / scale), median, scale, name


def linear_weights(returns: np.ndarray) -> np.ndarray:
    """(r - min) / (max - min); all ones when every return is equal."""
    low, high = float(returns.min()), float(returns.max())
    if high == low:
        return np.ones_like(returns)
    return (returns - low) / (high - low)


def compute_weights(returns: np.ndarray, config: WeightConfig) -> WeightResult:
    """Weights for `returns` (N,) under `config`; raises DataError on empty or non-finite returns."""
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 1 or returns.size == 0:
        raise DataError(f"returns must be a non-empty 1-D array, got shape {returns.shape}")
    if not np.all(np.isfinite(returns)):
        raise DataError(f"{int((~np.isfinite(returns)).sum())} return(s) are not finite")
    median, scale, spread = float(np.median(returns)), float("nan"), "none"
    if config.scheme == "exp":
        weights, median, scale, spread = exponential_weights(returns, config.beta)
    elif config.scheme == "linear":
        weights = linear_weights(returns)
    else:
        weights = np.ones_like(returns)
    if config.clip is not None:
        weights = np.clip(weights, *config.clip)
    return WeightResult(weights, median, scale, spread)


def summarize_weights(weights: np.ndarray, clip: tuple[float, float] | None = None) -> dict[str, float]:
    """Count, mean, std, min, quantiles, max and the share at each clip bound."""
    weights = np.asarray(weights, dtype=np.float64)
    q = np.quantile(weights, [0.05, 0.25, 0.5, 0.75, 0.95])
    out = {
        "count": float(weights.size),
        "mean": float(weights.mean()),
        "std": float(weights.std()),
        "min": float(weights.min()),
        "p05": float(q[0]),
        "p25": float(q[1]),
        "median": float(q[2]),
        "p75": float(q[3]),
        "p95": float(q[4]),
        "max": float(weights.max()),
    }
    if clip is not None:
        out["share_at_low"] = float(np.mean(weights <= clip[0]))
        out["share_at_high"] = float(np.mean(weights >= clip[1]))
    return out
