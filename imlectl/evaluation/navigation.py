"""Navigation evaluation on the seeded UCY evaluation set of an `eth-ucy-windows` artifact (paper V-B).

Open loop (the paper's Table IV): one plan per scene from the window's current state, executed in full; the
robot path p_0..p_H is judged against the ground-truth pedestrians (nav_metrics.py).

Closed loop (paper V-B "Mobile Robot": 50 Hz replanning, batch 8): simulated time advances in ticks of
1 / rate_hz over the window's horizon (H dt seconds). At each tick the robot replans from its own state and
the latest pedestrian observations, which are replayed from the data (the ground-truth state at the last data
step at or before now); the previous accepted plan, shifted to now, is the warm start. A plan whose measured
wall-clock latency exceeds the tick is a deadline miss: it is dropped and the robot keeps executing the
previous plan (shifted); the very first plan is always used. Controls are piecewise constant over the plan's
dt steps and integrated exactly. Reported: achieved rate (plans on time per simulated second), latency
p50 / p99, deadline misses, and the same metrics on the path sampled at the data steps.

Replan (`protocol="replan"`, the loop of the CFM-MPPI evaluation code, m-kazuki/cfm_mppi
`evaluation/eval_cfm_mppi_doubleintegrator.py`): at every data step t = 0..H-1 the robot plans from its own
state toward the fixed goal, which is due at the end of the window (H - t steps later); the first control is
executed for one dt, and the pedestrians move to their recorded positions. The planners keep their H-step
plans: steps past the window's end are padding that the cost ignores (NavPlanContext.steps_left). The
previous step's plan, shifted by dt, is the warm start. Collisions are checked on the executed path.

Deviation: the paper does not describe its evaluation loop; time is simulated (the robot does not move
while a plan is computed), so latency affects only which plan is executed, not where the robot is.
Artifact (kind `navigation-evaluation`, task "ucy"): `summary.parquet` (one row), `scenes.parquet` (one row per
scene), `latency.parquet` (one row per plan), `rollouts.hdf5` (paths, plans, candidates, pedestrians for
plots and MCAP), `manifest.json`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
import torch

from imlectl.artifacts import input_record, read_arrays, read_manifest, read_table
from imlectl.artifacts.manifest import check_schema
from imlectl.datasets.eth_ucy.windows import read_nav_windows
from imlectl.errors import ConfigError
from imlectl.evaluation.artifact import LATENCY_FILE, ROLLOUTS_FILE, read_summary, write_evaluation
from imlectl.evaluation.kinds import NAVIGATION_EVALUATION_KIND, NAVIGATION_EVALUATION_SCHEMA_VERSION, NAVIGATION_TASK
from imlectl.evaluation.nav_metrics import COLLISION_RADII_M, SceneMetrics, scene_metrics
from imlectl.evaluation.stats import mean_and_stderr
from imlectl.evaluation.summaries import NavigationSummary
from imlectl.families import canonical_planner
from imlectl.planners.base import Plan, Planner
from imlectl.planners.nav_base import NavigationPlanner, NavPlanContext

WARMUP_PLANS: Final[int] = 3  # untimed plans before the first scene (one-off start-up costs)
WARMUP_STREAM: Final[int] = 2**31  # seed-sequence key of the warm-up draws
PEDESTRIAN_RULES: Final[tuple[str, ...]] = ("present", "full-track")  # which pedestrians a scene keeps
PROTOCOLS: Final[tuple[str, ...]] = ("open-loop", "replan")  # one plan per scene, or one per data step
OBSERVATIONS: Final[tuple[str, ...]] = ("current", "next")  # the pedestrians a plan at step t sees: t, or t + 1
STARTS: Final[tuple[str, ...]] = ("recorded", "rest")  # the robot starts with its recorded velocity, or at rest
# the fields of the summary (NavigationSummary) that repeat the evaluation's config
SUMMARY_FROM_CONFIG: Final[tuple[str, ...]] = (
    "planner", "radius_m", "scenes", "batch", "protocol", "closed_loop", "pedestrians", "observe", "start",
    "mppi_proposals", "neighbours", "eval_filter", "scenes_without_pedestrians", "rate_hz", "threads",
)  # fmt: skip


@dataclass(frozen=True)
class NavScenes:
    """E evaluation windows (world metres). States are x, y, vx, vy."""

    window_id: np.ndarray  # (E,) int64
    scene: np.ndarray  # (E,) str, file stem (students001, ...)
    scene_set: np.ndarray  # (E,) str (univ, zara1, ...)
    ego_history: np.ndarray  # (E, P+1, 4), the last row is the current state
    goal: np.ndarray  # (E, 2)
    neighbour_history: np.ndarray  # (E, M, P+1, 4)
    neighbour_mask: np.ndarray  # (E, M) bool: present at the current step
    neighbour_future: np.ndarray  # (E, M, H, 4) ground truth at t = 1..H
    neighbour_future_mask: np.ndarray  # (E, M, H) bool
    horizon: int
    dt_s: float
    observe_ahead: int = 0  # a plan at data step t sees the pedestrians at step t + observe_ahead (at most H)
    windows_options: dict[str, Any] = field(default_factory=dict)  # how the windows were cut (`windows_options`)

    def __post_init__(self) -> None:
        recorded = self.neighbour_future.shape[2]
        if recorded < self.horizon:
            raise ConfigError(
                f"horizon H {self.horizon} is longer than the scenes: their pedestrians are recorded for "
                f"{recorded} future steps"
            )

    def __len__(self) -> int:
        return len(self.window_id)

    def pedestrians(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth pedestrian states at t = 0..H (E, M, H+1, 4) and their mask (E, M, H+1); built once
        (every plan's context reads them), so treat them as read-only."""
        return self._pedestrians

    @cached_property
    def _pedestrians(self) -> tuple[np.ndarray, np.ndarray]:
        states = np.concatenate([self.neighbour_history[:, :, -1:], self.neighbour_future], axis=2)
        mask = np.concatenate(
            [self.neighbour_mask[..., None], self.neighbour_future_mask & self.neighbour_mask[..., None]], 2
        )
        return states, mask


def windows_options(config: dict[str, Any]) -> dict[str, Any]:
    """The scene options of an `eth-ucy-windows` artifact, from its manifest config (`data prepare eth-ucy`):
    the neighbour rule with its caps and the evaluation filter with its clearance (None where a rule has none).
    Artifacts written before these were options used the capped rule and the clear-start filter."""
    return {
        "neighbours": config.get("neighbours", "capped"),
        "neighbour_radius_m": config.get("neighbour_radius_m"),
        "max_neighbours": config.get("max_neighbours"),
        "eval_filter": config.get("eval_filter", "clear-start"),
        "eval_start_clearance_m": config.get("eval_start_clearance_m"),
    }


def load_eval_scenes(
    windows: Path,
    scenes: int | Sequence[int],
    pedestrians: str = "present",
    observe: str = "current",
    start: str = "recorded",
) -> NavScenes:
    """The evaluation set's first `scenes` windows (its seeded order), or the windows with these window ids.

    pedestrians: `present` keeps every pedestrian present at the window's current step, each counted while it
    is recorded; `full-track` keeps only those recorded at every step of the horizon, the rule of the CFM-MPPI
    evaluation code (it drops each obstacle with a missing step), for planning and collisions alike.
    observe: `current`, a plan at data step t sees the pedestrians' recorded states at t; `next`, at t + 1 (the
    CFM-MPPI evaluation's indexing: its obstacle column t is checked against the robot at t + 1).
    start: `recorded`, the robot starts with the ego's recorded velocity and history; `rest`, at rest, its
    history standing at the start (CFM-MPPI's robot starts at rest at the origin).
    ConfigError when the rule leaves no pedestrian in any of the scenes; single empty scenes are kept (as the
    CFM-MPPI evaluation keeps them) and counted in the summary.
    """
    for key, value, known in (
        ("pedestrians", pedestrians, PEDESTRIAN_RULES),
        ("observe", observe, OBSERVATIONS),
        ("start", start, STARTS),
    ):
        if value not in known:
            raise ConfigError(f"`{key}` must be one of {', '.join(known)}, got {value!r}")
    arrays, index, config = read_nav_windows(windows, "test")
    ids = index.window_id.to_numpy()
    if isinstance(scenes, int | np.integer):
        if not 0 < scenes <= len(ids):
            raise ConfigError(f"`scenes` must be in 1..{len(ids)} (the evaluation set of {windows}), got {scenes}")
        rows = np.arange(int(scenes))
    else:
        position = {int(i): row for row, i in enumerate(ids)}
        unknown = [int(i) for i in scenes if int(i) not in position]
        if unknown or len(scenes) == 0:
            shown = ", ".join(map(str, unknown[:5])) or "none given"
            raise ConfigError(
                f"scene id(s) {shown} not in the evaluation set of {windows} (window ids {ids.min()}..{ids.max()})"
            )
        rows = np.array([position[int(i)] for i in scenes])
    mask = arrays["neighbours/mask"][rows].astype(bool)
    future_mask = arrays["neighbours/future_mask"][rows].astype(bool)
    if pedestrians == "full-track":
        mask &= future_mask.all(axis=-1)
    if not mask.any():
        raise ConfigError(
            f"no pedestrian is left in the {len(rows)} scene(s) under `pedestrians` {pedestrians} (window ids "
            f"{', '.join(map(str, ids[rows][:5]))}{', ...' if len(rows) > 5 else ''}): nothing could collide; "
            "take more `scenes`" + (" or `pedestrians` present" if pedestrians == "full-track" else "")
        )
    ego = arrays["ego/history"][rows]
    if start == "rest":
        ego = np.concatenate([np.broadcast_to(ego[:, -1:, :2], ego[..., :2].shape), np.zeros_like(ego[..., 2:])], -1)
    return NavScenes(
        window_id=ids[rows].astype(np.int64),
        scene=index.scene.to_numpy()[rows].astype(str),
        scene_set=index.scene_set.to_numpy()[rows].astype(str),
        ego_history=ego,
        goal=arrays["ego/goal"][rows],
        neighbour_history=arrays["neighbours/history"][rows],
        neighbour_mask=mask,
        neighbour_future=arrays["neighbours/future"][rows],
        neighbour_future_mask=future_mask,
        horizon=int(config["horizon"]),
        dt_s=float(config["dt_s"]),
        observe_ahead=OBSERVATIONS.index(observe),
        windows_options=windows_options(config),
    )


@dataclass(frozen=True)
class PlanRecord:
    """One plan call: its timings and whether it met the deadline (always True open loop)."""

    generate_ms: float
    refine_ms: float
    select_ms: float
    wall_ms: float  # measured around the whole `plan` call
    on_time: bool


@dataclass(frozen=True)
class SceneResult:
    path: np.ndarray  # (H+1, 2) robot positions at the data steps t = 0..H
    first_plan: Plan  # the first plan (B = 1), for plots and MCAP
    records: list[PlanRecord]
    tick_path: np.ndarray | None = None  # (N+1, 2) closed loop: robot positions at every tick


@dataclass(frozen=True)
class NavigationResults:
    config: dict[str, Any]
    scenes: NavScenes
    results: list[SceneResult]
    metrics: SceneMetrics
    summary: NavigationSummary | None = None  # set by evaluate_navigation


def scene_context(
    scenes: NavScenes,
    i: int,
    radius: float,
    *,
    state: np.ndarray | None = None,
    history: np.ndarray | None = None,
    step: int = 0,
    previous: Plan | None = None,
    shift_s: float = 0.0,
    steps_left: int | None = None,
) -> NavPlanContext:
    """Context of scene i planned at data step `step` (0: the window's current step), its pedestrians as
    observed at step + scenes.observe_ahead; `steps_left`: the steps left to the goal (replan), None for all H."""
    peds, mask = scenes.pedestrians()
    seen = min(step + scenes.observe_ahead, scenes.horizon)
    state = scenes.ego_history[i, -1] if state is None else state
    return NavPlanContext(
        observation=state[None].astype(np.float32),
        goal=scenes.goal[i][None],
        previous=previous,
        neighbours=peds[i, :, seen][None],
        neighbour_mask=mask[i, :, seen][None],
        ego_history=(scenes.ego_history[i] if history is None else history)[None],
        radius_m=radius,
        horizon=scenes.horizon,
        dt_s=scenes.dt_s,
        previous_shift_s=shift_s,
        steps_left=steps_left,
    )


def _timed_plan(planner: Planner, ctx: NavPlanContext, generator: torch.Generator) -> tuple[Plan, float]:
    start = time.perf_counter()
    plan = planner.plan(ctx, generator=generator)
    return plan, (time.perf_counter() - start) * 1e3


def _record(plan: Plan, wall_ms: float, on_time: bool) -> PlanRecord:
    t = plan.timings
    return PlanRecord(t.generate_ms, t.refine_ms, t.select_ms, wall_ms, on_time)


def run_open_loop(
    planner: Planner, scenes: NavScenes, i: int, radius: float, generator: torch.Generator
) -> SceneResult:
    """One plan from the window's current state, executed in full."""
    plan, wall = _timed_plan(planner, scene_context(scenes, i, radius), generator)
    path = np.concatenate([scenes.ego_history[i, -1:, :2], plan.trajectory[0, :, :2]])
    return SceneResult(path, plan, [_record(plan, wall, True)])


def run_replan(planner: Planner, scenes: NavScenes, i: int, radius: float, generator: torch.Generator) -> SceneResult:
    """One plan per data step toward the fixed goal over the steps left, its first control executed (see the
    module docstring); the previous plan, shifted by one step, is the warm start."""
    dt, horizon = scenes.dt_s, scenes.horizon
    state = scenes.ego_history[i, -1].astype(np.float64).copy()
    history = list(scenes.ego_history[i].astype(np.float64))
    path = [state[:2].copy()]
    records: list[PlanRecord] = []
    plan: Plan | None = None
    first: Plan | None = None
    for t in range(horizon):
        hist = np.asarray(history[-scenes.ego_history.shape[1] :], np.float32)
        ctx = scene_context(
            scenes, i, radius, state=state.astype(np.float32), history=hist, step=t, previous=plan,
            shift_s=dt, steps_left=horizon - t,
        )  # fmt: skip
        plan, wall = _timed_plan(planner, ctx, generator)
        records.append(_record(plan, wall, True))
        first = first or plan
        u = plan.trajectory[0, 0, 2:4].astype(np.float64)
        state[:2] += dt * u
        state[2:] = u
        path.append(state[:2].copy())
        history.append(state.copy())
    assert first is not None
    return SceneResult(np.asarray(path), first, records)


def _control_at(plan: Plan, elapsed: float, dt: float) -> np.ndarray:
    controls = plan.trajectory[0, :, 2:4]
    return controls[min(int(np.floor(elapsed / dt + 1e-9)), len(controls) - 1)]


def run_closed_loop(
    planner: Planner, scenes: NavScenes, i: int, radius: float, rate_hz: float, generator: torch.Generator
) -> SceneResult:
    """Replan every 1 / rate_hz seconds on the latest observations (see the module docstring)."""
    dt, horizon = scenes.dt_s, scenes.horizon
    period = 1.0 / rate_hz
    ticks = max(1, int(round(horizon * dt * rate_hz)))
    duration = horizon * dt
    state = scenes.ego_history[i, -1].astype(np.float64).copy()
    history = list(scenes.ego_history[i].astype(np.float64))
    path = [state[:2].copy()]
    tick_path = [state[:2].copy()]
    records: list[PlanRecord] = []
    plan: Plan | None = None
    plan_time = 0.0
    first: Plan | None = None
    for k in range(ticks):
        now = k * period
        step = min(int(np.floor(now / dt + 1e-9)), horizon)
        hist = np.asarray(history[-scenes.ego_history.shape[1] :], np.float32)
        ctx = scene_context(
            scenes, i, radius, state=state.astype(np.float32), history=hist, step=step, previous=plan,
            shift_s=now - plan_time,
        )  # fmt: skip
        new, wall = _timed_plan(planner, ctx, generator)
        on_time = wall <= period * 1e3
        records.append(_record(new, wall, on_time))
        if on_time or plan is None:
            plan, plan_time = new, now
            first = first or new
        # integrate piecewise-constant controls exactly over [now, end], splitting at plan steps and data steps
        end = min((k + 1) * period, duration) if k < ticks - 1 else duration
        t = now
        while t < end - 1e-12:
            next_plan = plan_time + (np.floor((t - plan_time) / dt + 1e-9) + 1) * dt
            next_data = (np.floor(t / dt + 1e-9) + 1) * dt
            stop = min(end, next_plan, next_data)
            u = _control_at(plan, t - plan_time, dt)
            state[:2] += (stop - t) * u
            state[2:] = u
            t = stop
            if abs(t / dt - round(t / dt)) < 1e-9 and len(path) <= round(t / dt) <= horizon:
                path.append(state[:2].copy())
                history.append(state.copy())
        tick_path.append(state[:2].copy())
    assert first is not None and len(path) == horizon + 1, len(path)
    return SceneResult(np.asarray(path), first, records, np.asarray(tick_path))


def _check_planner(planner: Planner, scenes: NavScenes) -> None:
    if not isinstance(planner, NavigationPlanner):
        raise ConfigError(f"planner {planner.name!r} is not a navigation planner")
    horizon, dt = planner.horizon, planner.dt_s
    if horizon is not None and dt is not None and (horizon != scenes.horizon or abs(dt - scenes.dt_s) > 1e-9):
        raise ConfigError(
            f"the checkpoint was trained for H {horizon} at dt {dt:g} s, the scenes have H {scenes.horizon} "
            f"at dt {scenes.dt_s:g} s; use a checkpoint of the matching nav preset"
        )


def warm_up(planner: NavigationPlanner, data: NavScenes, radius: float, seed: int) -> None:
    """Untimed plans before the first scene: WARMUP_PLANS of scene 0, and for a planner with compiled graphs
    (`compiled` true) one plan through each graph it has: the busiest scene and that scene with one pedestrian
    (fewer than two are padded with empty slots, another graph), each planned cold and then warm-started from
    that plan as the closed loop does, so that no compilation falls inside a timed plan. Draws from its own
    stream: the scenes' draws are unchanged.
    """
    warm = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, WARMUP_STREAM]).generate_state(1)[0]))
    for _ in range(WARMUP_PLANS):
        planner.plan(scene_context(data, 0, radius), generator=warm)
    if not planner.compiled:
        return
    busiest = scene_context(data, int(np.argmax(data.neighbour_mask.sum(axis=1))), radius)
    alone = np.zeros_like(busiest.neighbour_mask)
    alone[0, np.flatnonzero(busiest.neighbour_mask[0])[:1]] = True
    for ctx in (busiest, replace(busiest, neighbour_mask=alone)):
        cold = planner.plan(ctx, generator=warm)
        planner.plan(replace(ctx, previous=cold, previous_shift_s=data.dt_s), generator=warm)


def check_protocol(protocol: str, closed_loop: bool = False) -> None:
    """ConfigError for an unknown protocol, or replan asked together with the closed loop."""
    if protocol not in PROTOCOLS:
        raise ConfigError(f"`protocol` must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    if closed_loop and protocol != "open-loop":
        raise ConfigError(
            f"`closed_loop` replans at `rate` on its own; it cannot be combined with `protocol` {protocol}"
        )


def run_scenes(
    planner: Planner,
    data: NavScenes,
    *,
    radius: float,
    seed: int,
    protocol: str = "open-loop",
    closed_loop: bool = False,
    rate_hz: float | None = None,
    progress: Callable[[int], None] | None = None,
    only: Sequence[int] | None = None,
) -> list[SceneResult]:
    """Warm up, then run every scene of `data` under the protocol (open loop, replan, or closed loop at
    `rate_hz`); scene i draws from the seed (seed, i). `only`: run just these scenes (indices into `data`), in
    this order, after the same warm-up (a worker's share, imlectl/evaluation/workers.py)."""
    check_protocol(protocol, closed_loop)
    _check_planner(planner, data)
    planner.reset()
    warm_up(planner, data, radius, seed)
    results = []
    for i in range(len(data)) if only is None else only:
        generator = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, i]).generate_state(1)[0]))
        planner.reset()
        if closed_loop:
            assert rate_hz is not None
            results.append(run_closed_loop(planner, data, i, radius, rate_hz, generator))
        elif protocol == "replan":
            results.append(run_replan(planner, data, i, radius, generator))
        else:
            results.append(run_open_loop(planner, data, i, radius, generator))
        if progress is not None:
            progress(1)
    return results


def run_scene_share(
    planner: Planner,
    *,
    only: Sequence[int],
    progress: Callable[[int], None] | None,
    windows: Path,
    scenes: int | Sequence[int],
    radius: float,
    seed: int,
    protocol: str,
    pedestrians: str,
    observe: str,
    start: str,
) -> list[SceneResult]:
    """A worker's share of `evaluate_navigation` (imlectl/evaluation/workers.py): the same scenes loaded, the
    same warm-up and protocol, only the scenes `only` run. Not for the closed loop (its deadlines)."""
    data = load_eval_scenes(Path(windows), scenes, pedestrians, observe, start)
    return run_scenes(planner, data, radius=radius, seed=seed, protocol=protocol, progress=progress, only=only)


def navigation_metrics(data: NavScenes, results: Sequence[SceneResult], radius: float) -> SceneMetrics:
    """The metrics of the executed paths against the ground-truth pedestrians, at 0.5 m, 0.7 m and `radius`."""
    peds, mask = data.pedestrians()
    radii = tuple(sorted({*COLLISION_RADII_M, float(radius)}))
    return scene_metrics(
        np.stack([r.path for r in results]),
        data.ego_history[:, -1, 2:4],
        data.goal,
        peds[:, :, 1:, :2],
        mask[:, :, 1:],
        data.dt_s,
        radii,
    )


def evaluate_navigation(
    planner: Planner,
    windows_path: Path,
    *,
    scenes: int | Sequence[int],
    radius: float,
    seed: int,
    protocol: str = "open-loop",
    closed_loop: bool = False,
    rate_hz: float | None = None,
    pedestrians: str = "present",
    observe: str = "current",
    start: str = "recorded",
    progress: Callable[[int], None] | None = None,
    parallel: Callable[[int], list[SceneResult]] | None = None,
) -> NavigationResults:
    """Evaluate `planner` on UCY scenes of an `eth-ucy-windows` artifact; returns results with their summary.

    scenes: a count (the first N of the seeded evaluation set) or explicit window ids. radius: the safety radius
    of the planning cost, in metres; collisions are reported at 0.5 and 0.7 m and at `radius`. protocol:
    `open-loop` (one plan per scene) or `replan` (one per data step; the module docstring). pedestrians,
    observe, start: the scene options (load_eval_scenes); the planner's K is its own (built with it). Scene i
    draws from the seed (seed, i). parallel: runs the scenes in worker processes instead of `planner`
    (imlectl/evaluation/workers.py): given the scene count, their results in scene order; `planner` then only
    describes them.
    """
    check_protocol(protocol, closed_loop)
    if not radius > 0:
        raise ConfigError(f"`cost.radius` must be > 0, got {radius}")
    if closed_loop and (rate_hz is None or not rate_hz > 0):
        raise ConfigError(f"`rate` must be > 0 for `closed_loop`, got {rate_hz}")
    data = load_eval_scenes(Path(windows_path), scenes, pedestrians, observe, start)
    if parallel is None:
        results = run_scenes(
            planner, data, radius=radius, seed=seed, protocol=protocol, closed_loop=closed_loop, rate_hz=rate_hz,
            progress=progress,
        )  # fmt: skip
    else:
        _check_planner(planner, data)  # before any worker starts
        results = parallel(len(data))
    metrics = navigation_metrics(data, results, radius)
    config = {
        "task": NAVIGATION_TASK,
        "planner": planner.name,
        "windows": str(windows_path),
        "radius_m": float(radius),
        "seed": seed,
        "scenes": len(data),
        "protocol": "closed-loop" if closed_loop else protocol,
        "closed_loop": closed_loop,
        "rate_hz": rate_hz,
        "pedestrians": pedestrians,
        "observe": observe,
        "start": start,
        "mppi_proposals": planner.proposal_rule,  # how MPPI refines proposals (imle-mppi & co.)
        **data.windows_options,
        # scenes left with no pedestrian to meet (full-track drops all of some): none can collide
        "scenes_without_pedestrians": int((~data.neighbour_mask.any(axis=1)).sum()),
        "batch": planner.num_candidates,
        "horizon": data.horizon,
        "dt_s": data.dt_s,
        "threads": torch.get_num_threads(),
    }
    out = NavigationResults(config, data, results, metrics)
    return replace(out, summary=summarize_navigation(out))


def summarize_navigation(results: NavigationResults) -> NavigationSummary:
    """The summary row: the metrics' means (and standard errors), throughput and latency percentiles."""
    c, m = results.config, results.metrics
    records = [r for res in results.results for r in res.records]
    wall = np.array([r.wall_ms for r in records])
    spread: dict[str, float] = {}  # each metric's mean over the scenes and its standard error
    metrics = {"goal_error_m": m.goal_error_m, "smoothness_mps": m.smoothness_mps, "jerk_mps3": m.jerk_mps3}
    for name, values in metrics.items():
        spread[name], spread[f"{name}_se"] = mean_and_stderr(values)
    achieved = None
    if c["closed_loop"]:
        achieved = float(sum(r.on_time for r in records) / (c["scenes"] * c["horizon"] * c["dt_s"]))
    return NavigationSummary(
        task=NAVIGATION_TASK,
        **{name: c[name] for name in SUMMARY_FROM_CONFIG},
        collision_rate=float(m.collision[c["radius_m"]].mean()),
        collision_rate_0p5m=float(m.collision[0.5].mean()),
        collision_rate_0p7m=float(m.collision[0.7].mean()),
        **spread,
        plans=len(records),
        plans_per_s=float(len(records) / (wall.sum() / 1e3)),
        latency_median_ms=float(np.median(wall)),
        latency_p95_ms=float(np.percentile(wall, 95)),
        latency_p99_ms=float(np.percentile(wall, 99)),
        generate_ms=float(np.median([r.generate_ms for r in records])),
        refine_ms=float(np.median([r.refine_ms for r in records])),
        select_ms=float(np.median([r.select_ms for r in records])),
        deadline_misses=int(sum(not r.on_time for r in records)),
        achieved_rate_hz=achieved,
    )


def write_navigation_evaluation(
    out: Path, results: NavigationResults, inputs: list[dict[str, str]] | None = None
) -> NavigationSummary:
    """Write the `navigation-evaluation` artifact atomically; returns its summary. `inputs` default to the
    windows."""
    scenes, summary = results.scenes, results.summary
    if summary is None:
        raise ValueError("navigation results without a summary: evaluate_navigation makes them")
    inputs = [input_record(Path(results.config["windows"]))] if inputs is None else inputs
    peds, mask = scenes.pedestrians()
    first = [r.first_plan for r in results.results]
    per_scene = {
        "scene_index": np.arange(len(scenes)),
        "window_id": scenes.window_id,
        "scene": scenes.scene,
        "scene_set": scenes.scene_set,
        **results.metrics.columns(),
        "plans": [len(r.records) for r in results.results],
        "deadline_misses": [sum(not p.on_time for p in r.records) for r in results.results],
        "latency_median_ms": [float(np.median([p.wall_ms for p in r.records])) for r in results.results],
    }
    latency = {
        "scene_index": [i for i, r in enumerate(results.results) for _ in r.records],
        "plan": [j for r in results.results for j in range(len(r.records))],
        **{
            name: [getattr(p, name) for r in results.results for p in r.records]
            for name in ("generate_ms", "refine_ms", "select_ms", "wall_ms", "on_time")
        },
    }
    rollouts = {
        "window_id": scenes.window_id,
        "paths": np.stack([r.path for r in results.results]).astype(np.float32),
        "goals": scenes.goal.astype(np.float32),
        "start_states": scenes.ego_history[:, -1].astype(np.float32),
        "plans": np.stack([p.trajectory[0] for p in first]).astype(np.float32),
        "candidates": np.stack([p.candidates[0] for p in first]).astype(np.float32),
        "costs": np.stack([p.costs[0] for p in first]).astype(np.float32),
        "pedestrians": peds.astype(np.float32),
        "pedestrian_mask": mask,
    }
    if results.results[0].tick_path is not None:
        rollouts["tick_paths"] = np.stack([r.tick_path for r in results.results]).astype(np.float32)
    write_evaluation(
        out,
        (NAVIGATION_EVALUATION_KIND, NAVIGATION_EVALUATION_SCHEMA_VERSION),
        results.config,
        summary,
        inputs,
        tables={"scenes.parquet": per_scene, LATENCY_FILE: latency},
        rollouts=rollouts,
        rollout_attrs={"dt_s": scenes.dt_s, "horizon": scenes.horizon},
    )
    return summary


@dataclass(frozen=True)
class NavigationEvaluation:
    """A navigation evaluation artifact read back."""

    path: Path
    config: dict[str, Any]
    summary: NavigationSummary
    scenes: pa.Table
    latency: pa.Table
    rollouts: dict[str, np.ndarray]


def _canonical_planner_record(record: dict[str, Any]) -> dict[str, Any]:
    """A copy of `record` whose "planner", where it has one, is the planner's one name."""
    if "planner" not in record:
        return dict(record)
    return {**record, "planner": canonical_planner(str(record["planner"]))}


def read_navigation_evaluation(path: Path) -> NavigationEvaluation:
    """Read a `navigation-evaluation` artifact; ArtifactError for any other kind.

    A planner recorded under an alias (`cfm-nav`, before `cfm` named the flow planner on both domains) reads as
    the planner it names (imlectl/families.py, `canonical_planner`).
    """
    path = Path(path)
    manifest = read_manifest(path, NAVIGATION_EVALUATION_KIND)
    check_schema(path, manifest, NAVIGATION_EVALUATION_SCHEMA_VERSION)
    config = _canonical_planner_record(manifest.config)
    if isinstance(config.get("summary"), dict):
        config["summary"] = _canonical_planner_record(config["summary"])
    summary = read_summary(path, NavigationSummary)
    return NavigationEvaluation(
        path=path,
        config=config,
        summary=replace(summary, planner=canonical_planner(summary.planner)),
        scenes=read_table(path / "scenes.parquet", required=("window_id", "goal_error_m")),
        latency=read_table(path / LATENCY_FILE, required=("wall_ms",)),
        rollouts=read_arrays(path / ROLLOUTS_FILE),
    )
