"""Export a navigation run's whole plan, `imle` or `imle-mppi`, as one ONNX graph for the torch-free navigation
planner (imlectl/planners/onnx_nav.py, which names the inputs and outputs and reads the metadata).

The graph is `NavPlanGraph`, a torch module made of the torch planners' own code, so nothing is written twice:
the generator's forward (`IMLEGenerator`) on given latents, the output normaliser, then `nav_cost_terms`
(imlectl/control/nav_cost.py) over the K candidates and the cheapest (`imle`), or `refine_proposals`
(imlectl/planners/mppi.py) with MPPI's draws given as an input through a `NoiseSource` (`imle-mppi`). The
scene's tensors are inputs, the safety radius among them (an inference-time choice). Dynamic axes: problems B,
pedestrian slots M (at least one) and counted steps S, carried by the shape of `previous` (the previous plan's
controls cut to the steps left, `NavScene.steps`), so the replan protocol's `steps_left` cuts the cost inside
the graph. Without a previous plan, `previous` is zeros and `has_previous` 0, which zeroes the previous-plan
term: the other terms are summed as `nav_cost` sums them. K, MPPI's sample count and iterations, the weights
of the cost and the time grid are constants, recorded in the metadata (`ExportedPlanInfo`).

Exporter: torch.export-based (`torch.onnx.export(dynamo=True)`, which needs onnxscript, in the deploy extra),
at opset 18; its notes on every export (torchvision's ops skipped, empty attributes typed as ints, torch's
deprecation warnings) are silenced. Deviation inside the graph: `NavScene` decides in Python whether every
pedestrian slot is filled (`dense`) and checks the radius; on graph inputs those are data-dependent branches,
so the graph's scene (`GraphScene`) always takes the masked path (the same costs when every slot is filled)
and the planner checks the radius in numpy (`NavPlanContext`). The dynamic-shape trace runs on fake tensors,
which `mppi.knot_weights` would keep in its cache: the cache is cleared after an export.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import torch
from torch import nn

from imlectl import __version__
from imlectl.artifacts import atomic_file, input_record
from imlectl.control.nav_cost import NavScene, nav_cost_terms
from imlectl.control.nav_cost_config import NavCostConfig
from imlectl.errors import ConfigError
from imlectl.export.requirements import check_exportable, onnx_module
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.imle import IMLEGenerator
from imlectl.models.registry import load_model
from imlectl.planners.generator import cheapest
from imlectl.planners.imle_nav import navigation_facts, proposal_mppi
from imlectl.planners.mppi import NoiseSource, knot_weights, nav_cost_fn, refine_proposals, single_integrator
from imlectl.planners.mppi_config import MPPIConfig
from imlectl.planners.onnx_nav import (
    INPUT_CONDITION,
    INPUT_GOAL,
    INPUT_HAS_PREVIOUS,
    INPUT_LATENTS,
    INPUT_NOISE,
    INPUT_PEDESTRIAN_MASK,
    INPUT_PEDESTRIAN_VELOCITIES,
    INPUT_PEDESTRIANS,
    INPUT_POSITION,
    INPUT_PREVIOUS,
    INPUT_RADIUS,
    INPUT_VELOCITY,
    OUTPUT_CANDIDATES,
    OUTPUT_CHOSEN,
    OUTPUT_COSTS,
    PLANNERS,
    ExportedPlanInfo,
)
from imlectl.planners.onnx_runtime import METADATA_KEY

NAV_OPSET: Final = 18  # the torch.export-based exporter's first opset
_TRACE_BATCH: Final = 2  # example sizes for the export; any work at run time
_TRACE_PEDESTRIANS: Final = 3
# the exporter's notes on every export: torchvision's ops skipped, empty attributes defaulted to ints
_CHATTY_LOGGERS: Final = ("torch.onnx", "onnx_ir")


@dataclass(frozen=True)
class GraphScene(NavScene):
    """The scene inside the exported graph: always masked, the radius a tensor (module docstring)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "dense", False)


def gated_cost(has_previous: torch.Tensor) -> Callable[[torch.Tensor, NavScene, NavCostConfig], torch.Tensor]:
    """`nav_cost` with its previous-plan term times `has_previous` (B,): the cost without a previous plan where
    it is 0. The terms are summed in `nav_cost`'s order."""

    def total(controls: torch.Tensor, scene: NavScene, config: NavCostConfig) -> torch.Tensor:
        terms = nav_cost_terms(controls, scene, config)
        terms["previous"] = terms["previous"] * has_previous[:, None]
        return torch.stack(list(terms.values())).sum(0)

    return total


def replayed_noise(noise: torch.Tensor) -> NoiseSource:
    """MPPI's draws given as `noise` (B, iterations, ...): iteration i's are noise[:, i]."""
    draws = iter(noise.unbind(1))

    def draw(shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        return next(draws).reshape(shape).to(dtype)

    return draw


class NavPlanGraph(nn.Module):
    """The whole navigation plan of a generator (module docstring): inputs and outputs as
    imlectl/planners/onnx_nav.py names them, in that order (`noise` last, imle-mppi only)."""

    def __init__(
        self,
        model: IMLEGenerator,
        info: CheckpointInfo,
        num_candidates: int,
        cost: NavCostConfig,
        mppi: MPPIConfig | None,
    ):
        super().__init__()
        self.model = model.eval()
        self.normalizer = info.normalizer
        self.num_candidates = num_candidates
        self.cost = cost
        self.mppi = mppi
        self.dt_s = navigation_facts(info)[0].dt_s

    def forward(
        self,
        cond: torch.Tensor,
        z: torch.Tensor,
        position: torch.Tensor,
        velocity: torch.Tensor,
        goal: torch.Tensor,
        pedestrians: torch.Tensor,
        pedestrian_velocities: torch.Tensor,
        pedestrian_mask: torch.Tensor,
        previous: torch.Tensor,
        has_previous: torch.Tensor,
        radius: torch.Tensor,
        noise: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        batch = cond.shape[0]
        out = self.model(z.flatten(0, 1), cond)  # each condition serves its problem's K latents
        controls = self.normalizer.unnormalize(out.view(batch, self.num_candidates, *out.shape[1:]))
        scene = GraphScene(
            position=position, velocity=velocity, goal=goal, obstacles=pedestrians,
            obstacle_velocities=pedestrian_velocities, obstacle_mask=pedestrian_mask, radius_m=radius,  # type: ignore[arg-type]
            dt_s=self.dt_s, previous=previous, steps=previous.shape[1],
        )  # fmt: skip
        total = gated_cost(has_previous)
        if self.mppi is None:
            costs = total(controls, scene, self.cost)
            return controls, costs, cheapest(controls, costs)
        assert noise is not None
        cost = nav_cost_fn(scene, self.cost, total)
        dynamics = single_integrator(self.dt_s)
        result = refine_proposals(controls, position, dynamics, cost, self.mppi, replayed_noise(noise))
        return result.candidates, result.costs, result.actions


def noise_shape(mppi: MPPIConfig | None, num_candidates: int, horizon: int) -> tuple[int, ...]:
    """The MPPI draws per problem, (iterations, P, S, N, 2) or for `best` (iterations, S, N, 2); () without MPPI."""
    if mppi is None:
        return ()
    per_iteration = (mppi.num_samples, mppi.noise_knots or horizon, 2)
    if mppi.proposals == "best":  # MPPI from the cheapest proposal only
        return (mppi.iterations, *per_iteration)
    return (mppi.iterations, num_candidates, *per_iteration)


def nav_plan_bytes(
    model: torch.nn.Module,
    info: CheckpointInfo,
    planner: str = "imle",
    num_candidates: int | None = None,
    *,
    cost: NavCostConfig | None = None,
    mppi: MPPIConfig | None = None,
    source: dict[str, str] | None = None,
) -> bytes:
    """The serialised ONNX model of a float32 navigation generator's whole `planner` plan, with its metadata.

    `num_candidates` K (default: the run's `plan.num_candidates`); `cost` (default: NavCostConfig()); `mppi`
    for imle-mppi (default: its proposal settings, imlectl/planners/imle_nav.py `proposal_mppi`).
    """
    onnx = onnx_module(dynamo=True)
    layout, cond_norm = navigation_facts(info)
    if planner not in PLANNERS:
        raise ConfigError(f"`planner` {planner} cannot be exported; a navigation run exports {' or '.join(PLANNERS)}")
    check_exportable(model, num_candidates)
    k = num_candidates or info.run.plan.num_candidates
    cost = cost or NavCostConfig()
    mppi = (mppi or proposal_mppi()) if planner == "imle-mppi" else None
    metadata = ExportedPlanInfo(
        planner=planner,
        env=info.env,
        layout=layout,
        condition_low=cond_norm.low,
        condition_high=cond_norm.high,
        control_low=info.normalizer.low,
        control_high=info.normalizer.high,
        latent_dim=model.latent_dim,
        num_candidates=k,
        cost=cost,
        mppi=mppi,
        noise_shape=noise_shape(mppi, k, layout.horizon),
        step=info.step,
        imlectl_version=__version__,
        source=source or {},
    )
    graph = NavPlanGraph(model, info, k, cost, mppi)
    proto = _export(graph, metadata)
    proto.producer_name, proto.producer_version = "imlectl", __version__
    proto.doc_string = f"imlectl navigation plan ({planner}): condition, latents and scene -> candidates, costs, plan"
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, metadata.to_json()
    onnx.checker.check_model(proto)
    return proto.SerializeToString()


def export_nav_plan(run_dir: Path, out: Path, planner: str = "imle", num_candidates: int | None = None) -> Path:
    """Write the EMA generator of navigation run `run_dir` with its `planner` plan to `out` (.onnx), atomically."""
    model, info = load_model(run_dir)
    content = nav_plan_bytes(model, info, planner, num_candidates, source=input_record(run_dir))
    with atomic_file(out, ".onnx", [run_dir]) as tmp:
        tmp.write_bytes(content)
    return out


def _export(graph: NavPlanGraph, info: ExportedPlanInfo) -> Any:
    """The ONNX ModelProto of `graph`, traced on a small example whose pedestrian mask holds an empty slot."""
    b, m, h = _TRACE_BATCH, _TRACE_PEDESTRIANS, info.layout.horizon
    batch, slots = torch.export.Dim("batch"), torch.export.Dim("pedestrians")
    counted = torch.export.Dim("steps", min=1, max=h)
    mask = torch.ones(b, m, dtype=torch.bool)
    mask[0, -1] = False
    # (name, example, dynamic axes), in the order of NavPlanGraph.forward; S below H, so it stays an axis of its own
    inputs: list[tuple[str, torch.Tensor, dict[int, Any] | None]] = [
        (INPUT_CONDITION, torch.zeros(b, info.layout.condition_dim), {0: batch}),
        (INPUT_LATENTS, torch.randn(b, info.num_candidates, info.latent_dim, h), {0: batch}),
        (INPUT_POSITION, torch.zeros(b, 2), {0: batch}),
        (INPUT_VELOCITY, torch.zeros(b, 2), {0: batch}),
        (INPUT_GOAL, torch.ones(b, 2), {0: batch}),
        (INPUT_PEDESTRIANS, torch.full((b, m, 2), 2.0), {0: batch, 1: slots}),
        (INPUT_PEDESTRIAN_VELOCITIES, torch.zeros(b, m, 2), {0: batch, 1: slots}),
        (INPUT_PEDESTRIAN_MASK, mask, {0: batch, 1: slots}),
        (INPUT_PREVIOUS, torch.zeros(b, max(1, h - 1), 2), {0: batch, 1: counted}),
        (INPUT_HAS_PREVIOUS, torch.ones(b), {0: batch}),
        (INPUT_RADIUS, torch.tensor(0.5), None),
    ]
    if info.noise_shape:
        inputs.append((INPUT_NOISE, torch.randn(b, *info.noise_shape), {0: batch}))
    names, args, shapes = zip(*inputs, strict=True)
    with warnings.catch_warnings(), _quiet(_CHATTY_LOGGERS), torch.no_grad():
        warnings.filterwarnings("ignore", category=UserWarning)
        warnings.filterwarnings("ignore", category=FutureWarning)
        try:
            program = _exported_program(graph, args, names, shapes)
        finally:
            knot_weights.cache_clear()  # it cached the fake tensors of the trace
    return program.model_proto


def _exported_program(graph: NavPlanGraph, args: Any, names: Any, shapes: Any) -> Any:
    return torch.onnx.export(
        graph,
        args,
        dynamo=True,
        input_names=list(names),
        output_names=[OUTPUT_CANDIDATES, OUTPUT_COSTS, OUTPUT_CHOSEN],
        dynamic_shapes=shapes,
        opset_version=NAV_OPSET,
        verbose=False,
    )


@contextmanager
def _quiet(names: tuple[str, ...]) -> Iterator[None]:
    """Only errors from the loggers `names` while the block runs."""
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)
