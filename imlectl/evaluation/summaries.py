"""The summary of each evaluation kind as a frozen dataclass: what `eval` returns and what readers get back.

One class per kind: `Maze2DSummary` (`maze2d-evaluation`), `LocomotionSummary` (`locomotion-evaluation`),
`NavigationSummary` (`navigation-evaluation`). A summary is written as it always was: `row()` is the one-row
`summary.parquet` and the manifest's `config["summary"]`, its fields the columns in their order.
`from_row` reads such a row back; a column an older artifact lacks takes the default that artifact was
written under (the field's default), and a column no field names is passed over. ArtifactError where a
column without a default is missing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, fields
from typing import Any, TypeVar

import numpy as np

from imlectl.errors import ArtifactError
from imlectl.evaluation.stats import latency_summary, mean_and_stderr

S = TypeVar("S", bound="Summary")


@dataclass(frozen=True, kw_only=True)
class Summary:
    """What every evaluation summary has."""

    task: str
    planner: str

    def row(self) -> dict[str, Any]:
        """Column name -> value, in the order written."""
        return asdict(self)

    @classmethod
    def from_row(cls: type[S], row: Mapping[str, Any], where: str = "summary") -> S:
        """The summary of a written row (`row()`, `summary.parquet`); `where` names it in the error."""
        known = {f.name for f in fields(cls)}
        missing = [f.name for f in fields(cls) if f.name not in row and f.default is MISSING]
        if missing:
            raise ArtifactError(f"{where}: the {cls.__name__} lacks {', '.join(missing)}")
        return cls(**{name: value for name, value in row.items() if name in known})


@dataclass(frozen=True, kw_only=True)
class EpisodeSummary(Summary):
    """Episodes' scores: the mean and standard error of the D4RL score and the return, per-plan latency."""

    episodes: int
    score_mean: float
    score_se: float
    return_mean: float
    return_se: float
    latency_median_ms: float
    latency_p95_ms: float


def episode_statistics(scores: np.ndarray, returns: np.ndarray, plan_ms: np.ndarray) -> dict[str, Any]:
    """The fields of an `EpisodeSummary` past task and planner: mean and standard error of the per-episode
    scores and returns, the median / p95 of the per-plan ms."""
    score, score_se = mean_and_stderr(np.asarray(scores))
    ret, ret_se = mean_and_stderr(np.asarray(returns))
    return {
        "episodes": len(scores),
        "score_mean": score,
        "score_se": score_se,
        "return_mean": ret,
        "return_se": ret_se,
        **latency_summary(np.asarray(plan_ms)),
    }


@dataclass(frozen=True, kw_only=True)
class Maze2DSummary(EpisodeSummary):
    """A Maze2D evaluation: one open-loop plan per episode, so the latency is per episode."""

    threads: int


@dataclass(frozen=True, kw_only=True)
class LocomotionSummary(EpisodeSummary):
    """A D4RL locomotion evaluation: a plan per env step, `plans` in all, episodes of `steps_mean` steps."""

    steps_mean: float
    plans: int
    threads: int


@dataclass(frozen=True, kw_only=True)
class NavigationSummary(Summary):
    """A UCY navigation evaluation: the scene metrics' means (goal error, smoothness, jerk with their standard
    errors), collision rates, throughput and latency percentiles, and the options the scenes ran under.

    The defaults are what an evaluation written before the option existed ran under; `from_row` takes an
    older row's protocol from its `closed_loop`.
    """

    radius_m: float
    scenes: int
    batch: int
    protocol: str = "open-loop"
    closed_loop: bool
    pedestrians: str = "present"
    observe: str = "current"
    start: str = "recorded"
    mppi_proposals: str | None = None
    neighbours: str = "capped"
    eval_filter: str = "clear-start"
    scenes_without_pedestrians: int | None = None  # None: not recorded
    collision_rate: float  # at radius_m
    # at nav_metrics.COLLISION_RADII_M
    collision_rate_0p5m: float
    collision_rate_0p7m: float
    goal_error_m: float
    goal_error_m_se: float
    smoothness_mps: float
    smoothness_mps_se: float
    jerk_mps3: float
    jerk_mps3_se: float
    plans: int
    plans_per_s: float
    latency_median_ms: float
    latency_p95_ms: float
    latency_p99_ms: float
    generate_ms: float
    refine_ms: float
    select_ms: float
    rate_hz: float | None
    deadline_misses: int
    achieved_rate_hz: float | None  # closed loop: plans on time per simulated second
    threads: int

    @classmethod
    def from_row(cls, row: Mapping[str, Any], where: str = "summary") -> NavigationSummary:
        if "protocol" not in row and "closed_loop" in row:
            row = {**row, "protocol": "closed-loop" if row["closed_loop"] else "open-loop"}
        return super().from_row(row, where)


EvaluationSummary = Maze2DSummary | LocomotionSummary | NavigationSummary
