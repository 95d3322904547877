"""The options of `imlectl eval` by domain: one frozen dataclass each for Maze2D, locomotion and navigation.

They are the one place that says which option a task takes and what it defaults to: `task_options` builds
the task's dataclass from the options given and refuses one that belongs to another domain, naming it
(imlectl/option_groups.py). Each runs its domain's evaluation (imlectl/evaluation/run.py) with the options
every task shares (`Common`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imlectl.errors import ConfigError
from imlectl.evaluation.kinds import LOCOMOTION_TASKS, MAZE2D_TASKS, NAVIGATION_TASK, TASKS
from imlectl.option_groups import given_options

if TYPE_CHECKING:
    from imlectl.evaluation.summaries import LocomotionSummary, Maze2DSummary, NavigationSummary
    from imlectl.models.runtime import Runtime


@dataclass(frozen=True)
class Common:
    """What every task's evaluation takes."""

    task: str
    planner: str
    checkpoint: Path | None
    seed: int
    out: Path
    runtime: Runtime
    workers: int = 1


@dataclass(frozen=True)
class Maze2DOptions:
    """Maze2D (D4RL's protocol): episodes from random start cells to the goal, or a random target each."""

    episodes: int = 50
    multi_task: bool = False
    candidates: int | None = None

    @property
    def progress_total(self) -> int:
        return self.episodes

    def evaluate(self, common: Common, progress: Callable[[int], None] | None = None) -> Maze2DSummary:
        from imlectl.evaluation.run import evaluate

        return evaluate(
            task=common.task, planner=common.planner, checkpoint=_needs_checkpoint(common), episodes=self.episodes,
            seed=common.seed, out=common.out, multi_task=self.multi_task, num_candidates=self.candidates,
            runtime=common.runtime, progress=progress, workers=common.workers,
        )  # fmt: skip


@dataclass(frozen=True)
class LocomotionOptions:
    """D4RL locomotion: score-ranked MPC episodes in MuJoCo, the candidates ranked by a value run; with dtype int8
    the networks calibrated on `calibration`, the generator's training windows."""

    value: Path | None = None
    episodes: int = 50
    max_steps: int = 1000
    candidates: int | None = None
    calibration: Path | None = None

    @property
    def progress_total(self) -> int:
        return self.episodes * self.max_steps

    def evaluate(self, common: Common, progress: Callable[[int], None] | None = None) -> LocomotionSummary:
        from imlectl.evaluation.run import evaluate_locomotion_task

        return evaluate_locomotion_task(common, self, progress)


@dataclass(frozen=True)
class NavigationOptions:
    """UCY navigation (`--task ucy`): seeded scenes of an eth-ucy-windows artifact, replanned or open loop; with
    dtype int8 the generator calibrated on `calibration`, its training windows."""

    data: Path | None = None
    scenes: int = 500
    radius: float = 0.5
    protocol: str | None = None  # None: replan, or open-loop under --closed-loop (which runs its own loop)
    closed_loop: bool = False
    rate: float | None = None
    candidates: int | None = None
    cost: tuple[str, ...] = ()
    mppi: tuple[str, ...] = ()
    pedestrians: str = "present"
    observe: str = "current"
    start: str = "recorded"
    calibration: Path | None = None

    @property
    def progress_total(self) -> int:
        return self.scenes

    def evaluate(self, common: Common, progress: Callable[[int], None] | None = None) -> NavigationSummary:
        from imlectl.evaluation.run import evaluate_ucy

        return evaluate_ucy(common, self, progress)


TaskOptions = Maze2DOptions | LocomotionOptions | NavigationOptions
DOMAINS: dict[str, type[Maze2DOptions] | type[LocomotionOptions] | type[NavigationOptions]] = {
    "Maze2D": Maze2DOptions,
    "locomotion": LocomotionOptions,
    "navigation (`task` ucy)": NavigationOptions,
}


def task_options(task: str, given: Mapping[str, Any]) -> TaskOptions:
    """The options of `task`'s domain from those given (name -> value; None, False or empty: not given).

    ConfigError for an unknown task, or an option given that the task's domain does not take, naming its domain.
    """
    if task in MAZE2D_TASKS:
        domain = "Maze2D"
    elif task in LOCOMOTION_TASKS:
        domain = "locomotion"
    elif task == NAVIGATION_TASK:
        domain = "navigation (`task` ucy)"
    else:
        raise ConfigError(f"unknown `task` {task!r}; known tasks: {', '.join(TASKS)}")
    return given_options(domain, DOMAINS, given, f"`task` {task}")


def _needs_checkpoint(common: Common) -> Path:
    if common.checkpoint is None:
        raise ConfigError(f"`task` {common.task} needs `checkpoint`")
    return common.checkpoint
