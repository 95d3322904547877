"""`imlectl bench`: planning latency and training speed, measured in-process.

Method (docs/benchmarks.md): every case is warmed up, then the cases are timed in interleaved rounds
(case 1, case 2, ..., case 1, case 2, ...) so that drift of the machine hits all of them alike; per-plan
wall time is split into generation / refinement / selection by the planners themselves. Comparisons are
ratios to a reference planner from the same run. Without a checkpoint the networks have random weights
(latency does not depend on training) and the result says so.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imlectl.config import check_layout, resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.envs.maze2d import Maze2DEnv
from imlectl.errors import ConfigError
from imlectl.evaluation.bench_loco import hopper_contexts, hopper_int8_networks, loco_planner
from imlectl.families import FAMILIES, canonical_planner
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.fastest import chosen_settings
from imlectl.models.precision import INT8, check_precision
from imlectl.models.registry import build_model, load_model
from imlectl.models.runtime import FLAGS_CHOSE, Runtime
from imlectl.planners.base import PlanContext, Planner
from imlectl.planners.int8 import Int8Network, calibrated_network
from imlectl.planners.locomotion import INT8_PLANNERS
from imlectl.planners.nav_int8 import nav_calibration
from imlectl.planners.registry import MAZE2D, NAVIGATION, build_planner, planner_spec, planners_for, wrap_model

_MAZE2D_DIMS = (4, 2)  # observation, action
_CASE_COLUMNS = ("planner", "batch", "dtype", "graph", "layout")  # what tells benchmark cases apart
BENCH_TASKS = ("maze2d", NAVIGATION, "loco")  # `imlectl bench --task` (the CLI also takes `nav` for navigation)
BENCH_PROBLEMS = dict(zip(BENCH_TASKS, ("maze2d", NAVIGATION, "locomotion"), strict=True))  # fastest.PROBLEMS


@dataclass(frozen=True)
class BenchCase:
    planner: str
    batch: int  # candidates per plan (K)
    dtype: str  # "fp32" | "bf16" | "mixed" | "int8" (imlectl/models/precision.py; int8: `int8_planners`)
    graph: str = "eager"  # how an IMLE planner runs its network: "eager" or "compiled" (others: always eager)
    layout: str = "channels-first"  # the network's memory layout (imlectl/models/unet.py)
    chosen_by: str = FLAGS_CHOSE  # who chose dtype, graph and layout (Runtime.chosen_by); not a case column


def bench_cases(
    planners: list[str],
    batches: list[int],
    dtypes: list[str | None],
    graphs: list[str] | None = None,
    layouts: list[str] | None = None,
    device: str = "cpu",
    task: str = "maze2d",
    attention: bool = False,
) -> list[BenchCase]:
    """Every planner x batch x dtype x graph x layout; graphs or layouts None, or a dtype None: the default rule's
    for the planner on `device` and bench `task`'s problem (imlectl/models/fastest.py), each graph given in its
    fastest layout.

    Planners without a compiled graph get one graph case, labelled "eager"; planners without a torch network
    (straight, mppi, imle-onnx) one layout case, "channels-first". dtype "mixed" runs only in the time-major
    layout: its cases in other layouts are left out (a ConfigError if that leaves none); likewise dtype "int8"
    runs only for the `int8_planners` of `task`, eager and channels-first. A planner alias (`cfm-nav`) gets the
    cases of the planner it names (`cfm`). `attention`: the checkpoint's network has attention blocks, which
    the default rule does not run time-major.
    """
    for layout in layouts or ():
        check_layout(layout)
    if "mixed" in dtypes and layouts and "time-major" not in layouts:
        check_precision("mixed", layouts[0])
    int8 = int8_planners(task)
    if INT8 in dtypes and not any(planner_spec(p).name in int8 for p in planners):
        raise ConfigError(
            f"bench `dtype` int8 runs the int8 networks of `planners` {', '.join(int8)} on `task` {task}; not of "
            f"{', '.join(planners)}"
        )
    problem = BENCH_PROBLEMS[task]
    cases: dict[tuple, BenchCase] = {}
    for planner in planners:
        spec = planner_spec(planner)
        for b, given, g, lay in product(batches, dtypes, graphs or [None], layouts or [None]):
            d, graph, layout, chosen_by = chosen_settings(
                given, g, lay, device, spec.compiled_graph, problem, attention
            )
            graph = graph if spec.compiled_graph else "eager"
            layout = layout if spec.torch_network else "channels-first"
            runs_int8 = spec.name in int8 and (graph, layout) == ("eager", "channels-first")
            if (d != "mixed" or layout == "time-major") and (d != INT8 or runs_int8):
                cases.setdefault((spec.name, b, d, graph, layout), BenchCase(spec.name, b, d, graph, layout, chosen_by))
    if INT8 in dtypes and not any(case.dtype == INT8 for case in cases.values()):
        raise ConfigError("bench `dtype` int8 runs on ONNX Runtime: `graph` eager and `layout` channels-first only")
    return list(cases.values())


def int8_planners(task: str) -> tuple[str, ...]:
    """The planners with int8 cases on bench `task`: the locomotion imle planner's networks (loco), the
    navigation generator of the `int8` planners (imle, imle-mppi; navigation), or the quantized generator of the
    ONNX planner (imle-onnx; maze2d)."""
    if task == "loco":
        return INT8_PLANNERS
    if task == NAVIGATION:
        return tuple(p for p in planners_for(NAVIGATION) if planner_spec(p).int8)
    return tuple(p for p in planners_for(MAZE2D) if planner_spec(p).onnx)


def random_weight_preset(task: str, planner: str) -> tuple[str, str] | None:
    """(family, preset) of the random-weight network a Maze2D bench of `planner` times: its family's
    `bench_preset` (imlectl/families.py); None where there is none (other tasks, checkpoint-free planners)."""
    spec = planner_spec(planner)
    if task != "maze2d" or MAZE2D not in spec.domains or not spec.families:
        return None
    preset = FAMILIES[spec.families[0]].bench_preset
    return (spec.families[0], preset) if preset else None


def _random_weight_model(task: str, planner: str, seed: int) -> tuple[torch.nn.Module, CheckpointInfo]:
    found = random_weight_preset(task, planner)
    if found is None:
        known = ", ".join(p for p in planners_for(MAZE2D) if random_weight_preset(task, p))
        raise ConfigError(f"no benchmark network for planner {planner!r} on task {task!r}; known: {known}")
    family, preset = found
    config = resolve_preset(preset)
    obs, act = _MAZE2D_DIMS
    info = CheckpointInfo(
        run=config,
        family=family,
        env="random-weights",
        observation_dim=obs,
        transition_dim=obs + act,
        condition_dim=2 * obs,
        normalizer=LimitsNormalizer(-np.ones(obs + act, np.float32), np.ones(obs + act, np.float32)),
        step=0,
        seed=seed,
        data_sha256="",
    )
    torch.manual_seed(seed)
    return build_model(info).eval(), info


def _bench_planner(
    task: str, case: BenchCase, checkpoint: Path | None, seed: int, device: str, data: Path | None
) -> Planner:
    runtime = Runtime(case.dtype, case.graph, case.layout, device, case.chosen_by)
    if task == "loco":
        if checkpoint is not None:
            raise ConfigError("bench `task` loco times random weights (latency needs no training); drop `checkpoint`")
        return loco_planner(case.planner, case.batch, runtime, seed)
    if case.dtype == INT8 and task == NAVIGATION:  # calibrated on the train split of `data`, timed on its test split
        assert checkpoint is not None and data is not None  # bench_planning checks them
        model, info, network = nav_int8_network(checkpoint, data, seed)
        return wrap_model(case.planner, model, info, case.batch, runtime, int8=network)
    if case.dtype == INT8:
        return _int8_planner(case, checkpoint, data, seed)
    spec = planner_spec(case.planner)
    if not spec.needs_checkpoint:
        return build_planner(case.planner, None, case.batch, runtime)
    if task == NAVIGATION and checkpoint is None:
        raise ConfigError(f"bench `task` navigation `planners` {case.planner} needs `checkpoint` (a navigation run)")
    model, info = load_model(checkpoint) if checkpoint else _random_weight_model(task, case.planner, seed)
    return wrap_model(case.planner, model, info, case.batch, runtime)


def _int8_planner(case: BenchCase, checkpoint: Path | None, data: Path | None, seed: int) -> Planner:
    """The ONNX planner of `case` on the int8 generator of `checkpoint`, calibrated on `data`."""
    from imlectl.planners.onnx_runtime import OnnxIMLEPlanner

    assert checkpoint is not None and data is not None  # bench_planning checks them
    model = int8_generator(checkpoint, data, seed)
    return OnnxIMLEPlanner(model, num_candidates=case.batch, threads=torch.get_num_threads())


@functools.cache
def int8_generator(checkpoint: Path, data: Path, seed: int) -> bytes:
    """The int8 ONNX model of run `checkpoint`, quantized in memory as `export onnx --quantize int8 --calibration
    data --seed seed` writes it (DEFAULT_CALIBRATION_WINDOWS windows); once per process, for every K."""
    from imlectl.artifacts import input_record
    from imlectl.export.onnx import onnx_model_bytes
    from imlectl.export.quantize import Quantization, quantize_model
    from imlectl.planners.int8 import DEFAULT_CALIBRATION_WINDOWS

    model, info = load_model(checkpoint)
    content = onnx_model_bytes(model, info, source=input_record(checkpoint))
    quantization = Quantization(INT8, data, DEFAULT_CALIBRATION_WINDOWS, seed)
    return quantize_model(content, info, model.latent_dim, quantization)


@functools.cache
def nav_int8_network(checkpoint: Path, data: Path, seed: int) -> tuple[torch.nn.Module, CheckpointInfo, Int8Network]:
    """The navigation generator of run `checkpoint`, its facts, and its int8 graph calibrated on the train split of
    `data` (imlectl/planners/nav_int8.py); once per process, shared by the int8 cases of every planner and K."""
    model, info = load_model(checkpoint)
    return model, info, calibrated_network(model, nav_calibration(data, info, model.latent_dim, seed=seed))


def int8_record(task: str, checkpoint: Path | None, data: Path | None, seed: int) -> dict[str, Any]:
    """The quantization record (imlectl/export/quantize.py) of the int8 cases' networks, calibration included:
    the locomotion imle planner's generator and value function (loco), the navigation generator (navigation), or
    the ONNX planner's generator."""
    from imlectl.planners.onnx_runtime import OnnxIMLEPlanner

    if task == "loco":
        return hopper_int8_networks(seed)[3].record()
    assert checkpoint is not None and data is not None  # bench_planning checks them
    if task == NAVIGATION:
        return nav_int8_network(checkpoint, data, seed)[2].record
    record = OnnxIMLEPlanner(int8_generator(checkpoint, data, seed)).quantization
    assert record is not None  # quantize_model writes it
    return record


def nav_contexts(windows: Path, count: int, radius: float = 0.5) -> list[PlanContext]:
    """Planning problems from the first `count` scenes of a UCY evaluation set."""
    from imlectl.evaluation.navigation import load_eval_scenes, scene_context

    scenes = load_eval_scenes(windows, count)
    return [scene_context(scenes, i, radius) for i in range(len(scenes))]


def maze2d_contexts(count: int, seed: int) -> list[PlanContext]:
    """Planning problems from real Maze2D resets (umaze), start and goal."""
    env = Maze2DEnv("umaze")
    rng = np.random.default_rng(seed)
    goal = np.concatenate([env.target, np.zeros(2)]).astype(np.float32)[None]
    return [PlanContext(env.reset(rng)[None].astype(np.float32), goal) for _ in range(count)]


def bench_contexts(task: str, count: int, seed: int, data: Path | None) -> list[PlanContext]:
    """`count` planning problems of a bench task: umaze resets, Hopper-v5 states, or UCY scenes from `data`."""
    if task == "maze2d":
        return maze2d_contexts(count, seed)
    if task == "loco":
        return hopper_contexts(count, seed)
    return nav_contexts(data, count)


def bench_planning(
    task: str,
    cases: list[BenchCase],
    *,
    checkpoint: Path | None,
    repeats: int,
    warmup: int,
    seed: int,
    data: Path | None = None,
    progress: Callable[[int], None] | None = None,
    device: str = "cpu",
    burst: int = 1,
) -> dict[str, list]:
    """Time every case `repeats` times, interleaved; returns the per-plan table as columns.

    Each round plans every case `burst` times in a row and times the last plan: with 1, each timed plan follows
    the other cases' plans, whose data has evicted its weights from the caches (a large Diffuser plan leaves a
    small IMLE one cold); with more, the timed plan follows its own, as on a robot running one planner.

    The networks run on `device` (imlectl/devices.py; cuda for the IMLE planners only).
    maze2d: real umaze resets, random weights unless `checkpoint`. navigation: the first `repeats` UCY scenes of
    the eth-ucy-windows artifact `data` with a 0.5 m safety radius; imle and imle-mppi need a navigation
    checkpoint.
    loco: Hopper-v5 states, hopper-sized imle / diffuser networks and value function with random weights.
    dtype "int8" (maze2d, imle-onnx): the generator of `checkpoint` quantized in memory, calibrated on the
    training windows `data` (`int8_generator`); (navigation, imle and imle-mppi): the generator's int8 graph,
    calibrated on the train split of `data`, whose test split holds the timed scenes (imlectl/planners/nav_int8.py);
    (loco, imle): the generator and value function on their int8
    graphs, calibrated on hopper states (imlectl/evaluation/bench_loco.py).
    """
    if task not in BENCH_TASKS:
        raise ConfigError(f"unknown bench `task` {task!r}; known: {', '.join(BENCH_TASKS)}")
    if repeats <= 0 or warmup < 0 or burst <= 0:
        raise ConfigError(f"`repeats` and `burst` must be > 0 and `warmup` >= 0, got {repeats}, {burst} and {warmup}")
    if task == NAVIGATION and data is None:
        raise ConfigError("bench `task` navigation needs `data` (an eth-ucy-windows artifact)")
    needs_run = task != "loco" and (checkpoint is None or data is None)
    if any(case.dtype == INT8 for case in cases) and needs_run:
        raise ConfigError(
            "bench `dtype` int8 quantizes `checkpoint`, a trained maze2d or navigation run, calibrated on `data`, "
            f"its training windows, or on `task` loco the random-weight networks (task {task}, checkpoint "
            f"{checkpoint}, data {data})"
        )
    for case in cases:
        if task != "loco":
            planner_spec(case.planner)
    planners = {case: _bench_planner(task, case, checkpoint, seed, device, data) for case in cases}
    contexts = bench_contexts(task, repeats, seed, data)
    rows: dict[str, list] = {k: [] for k in (*_CASE_COLUMNS, "repeat", "generate_ms")}
    rows |= {"refine_ms": []}
    rows |= {"select_ms": [], "total_ms": [], "wall_ms": []}
    with torch.no_grad():  # not inference_mode: guided planners take gradients inside (torch.enable_grad)
        for planner in planners.values():
            for index in range(warmup):
                planner.plan(contexts[index % len(contexts)])
        for repeat, ctx in enumerate(contexts):
            for case, planner in planners.items():
                for _ in range(burst - 1):
                    planner.plan(ctx, generator=torch.Generator().manual_seed(seed + repeat))
                start = time.perf_counter()
                plan = planner.plan(ctx, generator=torch.Generator().manual_seed(seed + repeat))
                wall = (time.perf_counter() - start) * 1e3
                for key in _CASE_COLUMNS:
                    rows[key].append(getattr(case, key))
                rows["repeat"].append(repeat)
                rows["generate_ms"].append(plan.timings.generate_ms)
                rows["refine_ms"].append(plan.timings.refine_ms)
                rows["select_ms"].append(plan.timings.select_ms)
                rows["total_ms"].append(plan.timings.total_ms)
                rows["wall_ms"].append(wall)
            if progress:
                progress(1)
    return rows


def summarize_planning(rows: dict[str, list], reference: str) -> list[dict[str, Any]]:
    """Median / p95 per case, each median's ratio to the reference planner's at the same batch and dtype, and to
    its own case's in float32 (`ratio_to_fp32`): the same planner and batch in float32 with the same graph and
    layout, or else in the first graph and layout float32 was timed in (an int8 case runs eager and channels-first
    beside the default rule's compiled time-major float32); NaN where fp32 was not timed.

    An IMLE planner's row refers to the reference with the same graph; any other planner's (always eager) to the
    reference with the first graph timed (without --graph the default rule's: what a user runs). Likewise for
    the layout: the reference's row with the same layout, or else the first layout it was timed in.
    """
    reference = canonical_planner(reference)  # the rows name a planner alias's planner
    keys = sorted(set(zip(*(rows[c] for c in _CASE_COLUMNS), strict=True)))
    columns = {c: np.array(rows[c]) for c in _CASE_COLUMNS}
    summary = []
    for key in keys:
        mask = np.logical_and.reduce([columns[c] == v for c, v in zip(_CASE_COLUMNS, key, strict=True)])
        wall = np.array(rows["wall_ms"])[mask]
        name, size, kind, how, layout = key
        summary.append(
            {
                "planner": name,
                "batch": int(size),
                "dtype": kind,
                "graph": how,
                "layout": layout,
                "needs_checkpoint": planner_spec(name).needs_checkpoint,  # what a report's latency split asks
                "median_ms": float(np.median(wall)),
                "p95_ms": float(np.percentile(wall, 95)),
                "generate_ms": float(np.median(np.array(rows["generate_ms"])[mask])),
                "refine_ms": float(np.median(np.array(rows["refine_ms"])[mask])),
                "select_ms": float(np.median(np.array(rows["select_ms"])[mask])),
                "plans_per_s": float(1e3 / np.median(wall)),
            }
        )
    by_key = {tuple(s[c] for c in _CASE_COLUMNS): s["median_ms"] for s in summary}
    first_fp32: dict[tuple, float] = {}  # (planner, batch) -> the median of the first float32 case timed
    for planner, batch, dtype, graph, layout in zip(*(rows[c] for c in _CASE_COLUMNS), strict=True):
        if dtype == "fp32":
            first_fp32.setdefault((planner, batch), by_key[(planner, batch, dtype, graph, layout)])
    cases = zip(rows["planner"], rows["graph"], rows["layout"], strict=True)
    timed = [(graph, layout) for planner, graph, layout in cases if planner == reference]
    first_graph, first_layout = timed[0] if timed else (None, None)
    ref_layouts = {lay for _, lay in timed}
    for s in summary:
        graph = s["graph"] if planner_spec(s["planner"]).compiled_graph else first_graph
        layout = s["layout"] if s["layout"] in ref_layouts else first_layout
        ref = by_key.get((reference, s["batch"], s["dtype"], graph, layout))
        s[f"ratio_to_{reference}"] = float(s["median_ms"] / ref) if ref else float("nan")
        own = by_key.get((s["planner"], s["batch"], "fp32", s["graph"], s["layout"]))
        fp32 = own or first_fp32.get((s["planner"], s["batch"]))
        s["ratio_to_fp32"] = float(s["median_ms"] / fp32) if fp32 else float("nan")
    return summary


PRECISION_PROBLEMS = 4  # problems the relative error of a low-precision case is measured on
PRECISION_PLANNERS = ("imle", "imle-mppi", "imle-onnx")  # planners whose bench rows get it (one forward pass each)


def add_precision_errors(
    summary: list[dict[str, Any]], task: str, checkpoint: Path | None, seed: int, data: Path | None = None
) -> None:
    """Add `rel_error_vs_fp32` to each summary row: 0 for fp32, NaN for planners not in PRECISION_PLANNERS."""
    for row in summary:
        if row["dtype"] == "fp32" or row["planner"] not in PRECISION_PLANNERS:
            row["rel_error_vs_fp32"] = 0.0 if row["dtype"] == "fp32" else float("nan")
            continue
        case = BenchCase(row["planner"], row["batch"], row["dtype"], "eager", row["layout"])
        row["rel_error_vs_fp32"] = precision_error(task, case, checkpoint, seed, data)


def precision_error(task: str, case: BenchCase, checkpoint: Path | None, seed: int, data: Path | None) -> float:
    """Median over PRECISION_PROBLEMS problems of ||x - x_fp32|| / ||x_fp32||, x what the network of `case`
    generated and x_fp32 the same planner's in float32, for the same latents (and MPPI noise).

    x is the candidates (Maze2D, locomotion: the generator's trajectories), for navigation their controls:
    the generator's output there, whose positions are integrated in world metres and would hide the error.
    """
    low = _bench_planner(task, case, checkpoint, seed, "cpu", data)
    reference = _bench_planner(task, replace(case, dtype="fp32"), checkpoint, seed, "cpu", data)
    generated = slice(2, 4) if task == NAVIGATION else slice(None)  # navigation candidates: [position, control]
    errors = []
    for index, ctx in enumerate(bench_contexts(task, PRECISION_PROBLEMS, seed, data)):
        x = low.plan(ctx, generator=torch.Generator().manual_seed(seed + index)).candidates[..., generated]
        x_ref = reference.plan(ctx, generator=torch.Generator().manual_seed(seed + index)).candidates[..., generated]
        errors.append(np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref))
    return float(np.median(errors))
