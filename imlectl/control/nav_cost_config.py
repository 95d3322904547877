"""The navigation cost's weights (`NavCostConfig`), apart from the cost itself so that they import no torch.

The cost (imlectl/control/nav_cost.py) is on torch tensors; its settings are read by planners that run without
torch too (the ONNX Runtime navigation planner, imlectl/planners/onnx_nav.py, whose exported graph holds them).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from imlectl.config import numeric_overrides
from imlectl.control.cbf import CBF_ALPHA
from imlectl.control.clf import CLF_RATE
from imlectl.errors import ConfigError


@dataclass(frozen=True)
class NavCostConfig:
    """Weights of the cost terms (imlectl/control/nav_cost.py's docstring gives each term's source)."""

    cbf_weight: float = 1.0  # CoBL CBF residual penalty (ours: weight)
    clf_weight: float = 0.01  # CoBL CLF residual penalty (ours: weight; V is in m^2)
    clearance_weight: float = 100.0  # CFM-MPPI exponential clearance cost
    clearance_sharpness: float = 20.0  # CFM-MPPI: exp(-20 (d - r)), per metre
    goal_weight: float = 0.1  # CFM-MPPI stage + terminal goal distance
    control_change_weight: float = 0.1  # CFM-MPPI ||u_t - u_{t-1}||
    previous_weight: float = 0.1  # CFM-MPPI consistency weight on the previous plan
    previous_discount: float = 0.9  # gamma: the deviation at step t counts gamma^t (ours)
    cbf_alpha: float = CBF_ALPHA  # a of the CBF condition (CoBL: 1)
    clf_rate: float = CLF_RATE  # l of the CLF condition (CoBL: 0.5)

    def __post_init__(self) -> None:
        for f in fields(self):
            if getattr(self, f.name) < 0:
                raise ConfigError(f"cost.{f.name} must be >= 0, got {getattr(self, f.name)}")
        if self.previous_discount > 1:
            raise ConfigError(f"cost.previous_discount must be in [0, 1], got {self.previous_discount}")


def cost_config(overrides: list[str] | None = None) -> NavCostConfig:
    """NavCostConfig with `name=value` overrides (`imlectl eval --cost`); ConfigError naming the valid keys."""
    return NavCostConfig(**numeric_overrides("cost", overrides or [], [f.name for f in fields(NavCostConfig)]))
