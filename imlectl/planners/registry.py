"""Planners by name, for `imlectl eval --planner` and `imlectl bench --planners`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from imlectl.errors import ConfigError
from imlectl.models.registry import load_model
from imlectl.planners.base import Planner
from imlectl.planners.imle import IMLEPlanner

# name -> (model families it plans with, factory(model, info, num_candidates))
PLANNERS: dict[str, tuple[tuple[str, ...], Callable[..., Planner]]] = {
    "imle": (("imle",), IMLEPlanner),
}


def check_planner(name: str) -> None:
    """Reject an unknown planner name, listing the known ones."""
    if name not in PLANNERS:
        raise ConfigError(f"unknown --planner {name!r}; known planners: {', '.join(PLANNERS)}")


def build_planner(name: str, checkpoint: Path, num_candidates: int | None = None) -> Planner:
    """Load `checkpoint` and wrap it in planner `name`; the checkpoint's family must suit the planner."""
    check_planner(name)
    families, factory = PLANNERS[name]
    if num_candidates is not None and num_candidates <= 0:
        raise ConfigError(f"--candidates must be > 0, got {num_candidates}")
    model, info = load_model(checkpoint)
    if info.family not in families:
        raise ConfigError(
            f"{checkpoint}: a {info.family} checkpoint; planner {name!r} needs one of: {', '.join(families)}"
        )
    return factory(model, info, num_candidates or info.run.plan.num_candidates)
