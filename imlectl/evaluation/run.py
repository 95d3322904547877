"""`imlectl eval`: build the planner, check it fits the task, run the task's protocol, write the artifact."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from imlectl.artifacts import input_record
from imlectl.artifacts.atomic import check_output
from imlectl.errors import ConfigError
from imlectl.evaluation.kinds import (
    LOCOMOTION_EVALUATION_KIND,
    LOCOMOTION_TASKS,
    MAZE2D_EVALUATION_KIND,
    MAZE2D_TASKS,
    NAVIGATION_EVALUATION_KIND,
    NAVIGATION_TASK,
    TASKS,
)
from imlectl.evaluation.maze2d import evaluate_maze2d
from imlectl.evaluation.results import write_maze2d_evaluation
from imlectl.evaluation.workers import check_workers, run_in_workers
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.models.runtime import DEFAULT_RUNTIME, Runtime
from imlectl.planners.nav_base import NavigationPlanner
from imlectl.planners.registry import MAZE2D, NAVIGATION, build_planner, planner_listing, planner_spec, planners_for

if TYPE_CHECKING:
    from imlectl.evaluation.options import Common, LocomotionOptions, NavigationOptions
    from imlectl.evaluation.summaries import LocomotionSummary, Maze2DSummary, NavigationSummary
    from imlectl.planners.base import Planner


def check_task_and_planner(task: str, planner: str, episodes: int) -> None:
    """Reject an unknown task or planner, a planner for another domain, or a non-positive episode count, before
    any work."""
    check_planner_for(task, planner)
    if episodes <= 0:
        raise ConfigError(f"`episodes` must be > 0, got {episodes}")


def check_planner_for(task: str, planner: str) -> None:
    """Reject an unknown task or planner, or a planner for another domain, listing the task's planners."""
    if task not in TASKS:
        raise ConfigError(f"unknown `task` {task!r}; known tasks: {', '.join(TASKS)}")
    if task not in LOCOMOTION_TASKS:
        domain = NAVIGATION if task == NAVIGATION_TASK else MAZE2D
        if domain not in planner_spec(planner).domains:
            listing = planner_listing(planners_for(domain))
            raise ConfigError(f"`planner` {planner} does not plan `task` {task}; its planners: {listing}")


def evaluate(
    *,
    task: str,
    planner: str,
    checkpoint: Path,
    episodes: int,
    seed: int,
    out: Path,
    multi_task: bool = False,
    num_candidates: int | None = None,
    runtime: Runtime = DEFAULT_RUNTIME,
    progress: Callable[[int], None] | None = None,
    workers: int = 1,
) -> Maze2DSummary:
    """Evaluate a planner on a Maze2D task; writes the `maze2d-evaluation` artifact to `out` and returns its
    summary. `workers`: as in `_run_episodes`."""
    check_task_and_planner(task, planner, episodes)
    check_workers(workers)
    if task not in MAZE2D_TASKS:
        raise ConfigError(f"`task` {task} is evaluated on scenes, not episodes: pass `data` WINDOWS")
    check_output(out, MAZE2D_EVALUATION_KIND, [checkpoint])
    if Path(checkpoint).suffix == ".onnx":  # an `imlectl export onnx` file: its embedded metadata
        from imlectl.planners.onnx_runtime import read_onnx_info

        info = read_onnx_info(checkpoint)
    else:
        info = read_checkpoint_info(checkpoint)
    if info.env != f"{task}-v1" or info.observation_dim != 4 or info.transition_dim != 6:
        raise ConfigError(
            f"{checkpoint}: trained on {info.env} (observation dim {info.observation_dim}, transition dim "
            f"{info.transition_dim}); `task` {task} needs a {task}-v1 checkpoint (4 and 6)"
        )
    build = partial(build_planner, planner, checkpoint, num_candidates, runtime)
    maze = task.removeprefix("maze2d-")
    run = partial(evaluate_maze2d, maze=maze, multi_task=multi_task)
    built, results = _run_episodes(build, run, episodes, seed, workers, progress)
    config = _episodes_config(
        task, planner, checkpoint, info.step, built, runtime, workers,
        {"episodes": episodes, "seed": seed, "multi_task": multi_task},
    )  # fmt: skip
    return write_maze2d_evaluation(out, results, config, [input_record(checkpoint)])


def evaluate_ucy(
    common: Common, options: NavigationOptions, progress: Callable[[int], None] | None = None
) -> NavigationSummary:
    """Evaluate a navigation planner on the seeded UCY scenes of an `eth-ucy-windows` artifact (paper V-B);
    writes the `navigation-evaluation` artifact to `common.out` and returns its summary.

    `options.cost`: `name=value` changes to the planning cost's weights (NavCostConfig), for every planner
    alike; `options.mppi`: to the MPPI settings (MPPIConfig) of a planner that refines with MPPI; the protocol
    (open-loop or replan; None: replan, or open-loop under the closed loop) and the scene options `pedestrians`,
    `observe`, `start`: imlectl/evaluation/navigation.py. `common.workers` > 1 splits the scenes over that many
    processes, each with this process's torch threads (imlectl/evaluation/workers.py); the results are the
    same. Not closed loop. Dtype int8 (imle, imle-mppi): the generator on its int8 graph, calibrated on
    DEFAULT_CALIBRATION_WINDOWS train windows of `options.calibration` drawn with the seed
    (imlectl/planners/nav_int8.py); the config records its quantization.
    """
    from imlectl.control.nav_cost_config import cost_config
    from imlectl.evaluation.navigation import (
        check_protocol,
        evaluate_navigation,
        run_scene_share,
        write_navigation_evaluation,
    )

    planner, checkpoint, seed, workers, data = (
        common.planner,
        common.checkpoint,
        common.seed,
        common.workers,
        options.data,
    )
    if data is None:
        raise ConfigError("`task` ucy needs `data` (an eth-ucy-windows artifact from `imlectl data prepare eth-ucy`)")
    protocol = options.protocol or ("open-loop" if options.closed_loop else "replan")
    check_planner_for(NAVIGATION_TASK, planner)
    check_protocol(protocol, options.closed_loop)
    check_workers(workers, options.closed_loop)
    calibration = options.calibration
    # the calibration windows are often `data` itself: one input record each
    inputs = list(dict.fromkeys([data, *([checkpoint] if checkpoint else []), *([calibration] if calibration else [])]))
    check_output(common.out, NAVIGATION_EVALUATION_KIND, inputs)
    settings = {"cost": cost_config(list(options.cost)), "mppi": options.mppi}  # every navigation planner's cost
    settings |= {"calibration": calibration, "calibration_seed": seed}
    build = partial(build_planner, planner, checkpoint, options.candidates, common.runtime, **settings)
    scene_options = {"scenes": options.scenes, "radius": options.radius, "seed": seed, "protocol": protocol}
    scene_options |= {"pedestrians": options.pedestrians, "observe": options.observe, "start": options.start}
    parallel = None
    if workers > 1:
        share = partial(run_scene_share, windows=data, **scene_options)
        parallel = partial(run_in_workers, build, share, workers=workers, seed=seed, progress=progress)
    torch.manual_seed(seed)
    built = build()
    results = evaluate_navigation(
        built, data, **scene_options, closed_loop=options.closed_loop, rate_hz=options.rate, progress=progress,
        parallel=parallel,
    )  # fmt: skip
    results.config["workers"] = workers
    results.config["checkpoint"] = None if checkpoint is None else str(checkpoint)
    results.config["cost"] = asdict(built.cost)
    if isinstance(built, NavigationPlanner) and built.mppi is not None:  # proposal rule: None for mppi
        results.config["mppi"] = asdict(built.mppi) | {"proposals": built.proposal_rule}
    results.config.update(common.runtime.record())
    if isinstance(built, NavigationPlanner) and built.quantization is not None:  # its int8 generator's record
        results.config.update(calibration=str(calibration), quantization=built.quantization)
    return write_navigation_evaluation(common.out, results, [input_record(path) for path in inputs])


def evaluate_locomotion_task(
    common: Common, options: LocomotionOptions, progress: Callable[[int], None] | None = None
) -> LocomotionSummary:
    """Score-ranked MPC on a D4RL locomotion task (imlectl/evaluation/locomotion.py); writes the
    `locomotion-evaluation` artifact to `common.out` and returns its summary. Workers: as in `_run_episodes`.

    dtype int8: the imle planner's networks on their int8 graphs, calibrated on DEFAULT_CALIBRATION_WINDOWS windows
    of `options.calibration` drawn with the seed (imlectl/planners/int8.py); the config records their quantization.
    """
    from imlectl.evaluation.locomotion import evaluate_locomotion, write_locomotion_evaluation
    from imlectl.planners.locomotion import LocomotionIMLEPlanner, check_locomotion_runtime, load_locomotion_planner

    task, planner, checkpoint, value = common.task, common.planner, common.checkpoint, options.value
    if checkpoint is None:
        raise ConfigError(f"`task` {task} needs `checkpoint`")
    if value is None:
        raise ConfigError(f"`task` {task} needs `value` (a run from `imlectl train --model value`)")
    episodes, max_steps, seed, workers = options.episodes, options.max_steps, common.seed, common.workers
    calibration = options.calibration
    check_task_and_planner(task, planner, episodes)
    check_workers(workers)
    if max_steps <= 0:
        raise ConfigError(f"`max_steps` must be > 0, got {max_steps}")
    check_locomotion_runtime(planner, common.runtime, calibration is not None)
    inputs = [checkpoint, value, *([calibration] if calibration else [])]
    check_output(common.out, LOCOMOTION_EVALUATION_KIND, inputs)
    info = read_checkpoint_info(checkpoint)
    if info.env.split("-")[0] != task:
        raise ConfigError(f"{checkpoint}: trained on {info.env}; `task` {task} needs a {task} checkpoint")
    build = partial(
        load_locomotion_planner, planner, checkpoint, value, options.candidates, common.runtime, calibration, seed
    )
    run = partial(evaluate_locomotion, env_family=task, max_steps=max_steps)
    built, results = _run_episodes(build, run, episodes, seed, workers, progress)
    config = _episodes_config(
        task, planner, checkpoint, info.step, built, common.runtime, workers,
        {"dataset": info.env, "value": str(value), "episodes": episodes, "max_steps": max_steps, "seed": seed},
    )  # fmt: skip
    if isinstance(built, LocomotionIMLEPlanner) and built.quantization is not None:  # its int8 networks' records
        config |= {"calibration": str(calibration), "quantization": built.quantization}
    return write_locomotion_evaluation(common.out, results, config, [input_record(path) for path in inputs])


def _run_episodes(
    build: Callable[[], Planner],
    run: Callable[..., list],
    episodes: int,
    seed: int,
    workers: int,
    progress: Callable[[int], None] | None,
) -> tuple[Planner, list]:
    """The planner `build` makes (torch seeded with `seed` first) and the results of `run(planner, episodes=,
    seed=, progress=)`. `workers` > 1 splits the episodes over that many processes, each with this process's
    torch threads (imlectl/evaluation/workers.py); the results are the same."""
    torch.manual_seed(seed)
    built = build()
    if workers == 1:
        return built, run(built, episodes=episodes, seed=seed, progress=progress)
    share = partial(run, episodes=episodes, seed=seed)
    return built, run_in_workers(build, share, episodes, workers=workers, seed=seed, progress=progress)


def _episodes_config(
    task: str,
    planner: str,
    checkpoint: Path,
    step: int,
    built: Planner,
    runtime: Runtime,
    workers: int,
    protocol: dict[str, Any],
) -> dict[str, Any]:
    """The config an episodes evaluation records: the planner and its checkpoint, the task's `protocol`
    settings, K, the runtime and the threads (an ONNX planner's own; an int8 file's dtype and quantization record)."""
    onnx = planner_spec(planner).onnx
    threads = built.threads if onnx else torch.get_num_threads()
    quantization = built.quantization if onnx else None  # an int8 file's record (imlectl/export/quantize.py)
    return {
        "task": task,
        "planner": planner_spec(planner).name,  # an alias (cfm-nav) records the planner it names
        "checkpoint": str(checkpoint),
        "checkpoint_step": step,
        **protocol,
        "num_candidates": built.num_candidates,
        **runtime.record(),
        **({"dtype": quantization["dtype"], "quantization": quantization} if quantization else {}),
        "threads": threads,
        "workers": workers,
    }
