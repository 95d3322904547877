"""MPPI's settings (`MPPIConfig`, imlectl/planners/mppi.py's docstring), apart from MPPI so that they import no torch:
the ONNX Runtime navigation planner (imlectl/planners/onnx_nav.py) reads them from its exported graph's metadata."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Final

from imlectl.config import numeric_overrides
from imlectl.errors import ConfigError


@dataclass(frozen=True)
class MPPIConfig:
    num_samples: int = 64  # K perturbed action sequences per nominal (paper: 64; imle-mppi: 32 per proposal)
    temperature: float = 0.5  # lambda of the softmax weights (paper: 0.5)
    # std of the Gaussian action perturbation, per component (m/s for navigation: the paper gives none; 0.1 is
    # where replanning reproduces the paper's MPPI rows, docs/benchmarks.md "Navigation: MPPI's noise")
    noise_sigma: float = 0.1
    iterations: int = 1  # updates per call, each re-centred on the last result (pytorch_mppi: 1 per command)
    max_action_norm: float | None = None  # actions are scaled back to this norm (None: unbounded)
    keep_nominal: bool = True  # sample 0 is the unperturbed nominal
    noise_knots: int = 0  # 0: independent noise per step; n >= 2: n knots, linear in between (module docstring)
    proposals: str = "per-proposal"  # how MPPI refines P proposals: one of PROPOSAL_RULES (module docstring)

    def __post_init__(self) -> None:
        if self.num_samples <= 0 or self.iterations <= 0:
            raise ConfigError(f"mppi.num_samples and mppi.iterations must be > 0, got {self.num_samples}")
        if not self.temperature > 0 or self.noise_sigma < 0:
            raise ConfigError(f"mppi.temperature must be > 0 and noise_sigma >= 0, got {self.temperature}")
        if self.noise_knots < 0 or self.noise_knots == 1:
            raise ConfigError(f"mppi.noise_knots must be 0 (per-step noise) or at least 2, got {self.noise_knots}")
        if self.proposals not in PROPOSAL_RULES:
            raise ConfigError(f"mppi.proposals must be one of {', '.join(PROPOSAL_RULES)}, got {self.proposals!r}")


PROPOSAL_RULES: Final[tuple[str, ...]] = ("per-proposal", "joint", "best")  # MPPIConfig.proposals
MPPI_SETTINGS: Final[tuple[str, ...]] = (
    "num_samples", "temperature", "noise_sigma", "noise_knots", "iterations", "max_action_norm", "proposals",
)  # fmt: skip


def mppi_config(base: MPPIConfig, overrides: list[str]) -> MPPIConfig:
    """`base` with `name=value` overrides (`imlectl eval --mppi`); ConfigError naming the valid names."""
    integers = [f.name for f in fields(MPPIConfig) if f.type == "int"]
    words = [item for item in overrides if item.partition("=")[0].strip() == "proposals"]
    numbers = [item for item in overrides if item not in words]
    values: dict[str, object] = dict(numeric_overrides("mppi", numbers, MPPI_SETTINGS, integers))
    if words:  # a word, checked by MPPIConfig; the last one given wins, as for the numbers
        values["proposals"] = words[-1].partition("=")[2].strip()
    return replace(base, **values)
