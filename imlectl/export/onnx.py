"""Export a trained IMLE generator to ONNX, for the torch-free ONNX Runtime planner (a navigation run's whole
plan: imlectl/export/onnx_nav.py).

The graph is `IMLEGenerator.forward(z (N, latent_dim, H), cond (N, C)) -> (N, H, D)` normalised, with a
dynamic batch axis N (= B K candidates), float32, EMA weights (the ones planning uses). The model's
`metadata_props["imlectl"]` holds the JSON of `ExportedModelInfo` (imlectl/planners/onnx_runtime.py):
dimensions, normaliser, env, checkpoint step, default K and the exporter's version. This module registers the
planner `imle-onnx` (`ONNX_PLANNER`, imlectl/planners/registry.py) for Maze2D and navigation alike, whose factory
exports in memory.

Exporter: torch.onnx's TorchScript exporter (`dynamo=False`), chosen by measurement over the torch.export-based one
(`dynamo=True`, which exports a navigation plan, imlectl/export/onnx_nav.py): on the umaze-sized generator (H 128,
random weights, a 2-core Intel Xeon with AVX-512) the two graphs agree to the bit, but the torch.export one ran 4-5
% slower on ONNX Runtime (K 1, one thread, interleaved: 4.09 against 4.28 ms in float32, 2.71 against 2.80 ms in
int8) and took 9-12 s to export against 1.4 s, which every in-memory `imle-onnx` planner pays. The TorchScript
exporter is deprecated upstream; when a torch removes it, this module's `traced_onnx` is the one place to switch.
Its tracer warns about tensor-to-bool conversions inside `F.group_norm`'s batch check; these bake nothing batch-
dependent into the graph (the parity tests run batches other than the traced one), so they are silenced here.

Mish goes into the graph in the network's own closed form (imlectl/models/activations.py: Exp, Add, Mul,
Div), not as the exporter's Softplus -> Tanh -> Mul: ONNX Runtime's Softplus kernel took 38% of a batch-64
Maze2D plan, and the closed form makes the whole plan about a quarter faster (docs/deploy.md).
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import Final

import torch

from imlectl import __version__
from imlectl.artifacts import atomic_file, input_record
from imlectl.control.nav_cost_config import NavCostConfig
from imlectl.errors import ConfigError
from imlectl.export.onnx_nav import NAV_OPSET, export_nav_plan, nav_plan_bytes
from imlectl.export.quantize import Quantization, quantize_model
from imlectl.export.requirements import check_exportable, generator_facts, onnx_module
from imlectl.models.checkpoint import CheckpointInfo, read_checkpoint_info
from imlectl.models.imle import IMLEGenerator
from imlectl.models.registry import load_model
from imlectl.planners.imle_nav import navigation_facts
from imlectl.planners.onnx_nav import OnnxNavPlanner
from imlectl.planners.onnx_runtime import (
    INPUT_CONDITION,
    INPUT_LATENTS,
    METADATA_KEY,
    ONNX_PLANNER_NAME,
    OUTPUT_TRAJECTORY,
    OnnxIMLEPlanner,
)
from imlectl.planners.registry import MAZE2D, NAVIGATION, PlannerSpec, register_planner

DEFAULT_OPSET: Final = 17  # ONNX Runtime >= 1.13 runs it; 18+ adds nothing this graph uses
MIN_OPSET: Final = 13
MAX_OPSET: Final = 20  # the TorchScript exporter's newest in torch 2.13
_TRACE_BATCH: Final = 2  # example batch for tracing; any size works at run time


def export_onnx(
    run_dir: Path,
    out: Path,
    *,
    num_candidates: int | None = None,
    opset: int | None = None,
    planner: str | None = None,
    quantization: Quantization | None = None,
) -> Path:
    """Write the EMA generator of imle run `run_dir` to `out` (.onnx), atomically; returns `out`.

    `num_candidates` is the default K stored for planners (default: the run's `plan.num_candidates`);
    `quantization`: int8 instead of float32 (imlectl/export/quantize.py). A navigation run's whole `planner`
    plan (imle, the default, or imle-mppi) is exported instead, in float32 with K fixed
    (imlectl/export/onnx_nav.py); its opset is NAV_OPSET.
    """
    out = Path(out)
    if out.suffix != ".onnx":
        raise ConfigError(f"`out` must be a .onnx file, got {out}")
    info = read_checkpoint_info(run_dir)
    if info.family != "imle":
        raise ConfigError(f"{run_dir}: a {info.family} checkpoint; ONNX export supports imle generators only")
    if info.navigation is not None:
        if opset not in (None, NAV_OPSET):
            raise ConfigError(f"`opset`: a navigation plan is exported at opset {NAV_OPSET}, got {opset}")
        if quantization is not None:
            raise ConfigError("`quantize`: a navigation plan is exported in float32 only")
        return export_nav_plan(run_dir, out, planner or "imle", num_candidates)
    if planner not in (None, "imle"):
        raise ConfigError(f"`planner` {planner}: a {info.env} run exports its imle generator only")
    model, info = load_model(run_dir)
    content = onnx_model_bytes(model, info, num_candidates, opset, source=input_record(run_dir))
    if quantization is not None:
        content = quantize_model(content, info, model.latent_dim, quantization)
    with atomic_file(out, ".onnx", [run_dir, *([quantization.calibration] if quantization else [])]) as tmp:
        tmp.write_bytes(content)
    return out


def onnx_model_bytes(
    model: torch.nn.Module,
    info: CheckpointInfo,
    num_candidates: int | None = None,
    opset: int | None = None,
    *,
    source: dict[str, str] | None = None,
) -> bytes:
    """The serialised ONNX model of a float32 IMLE generator, with its imlectl metadata."""
    onnx = onnx_module()
    opset = DEFAULT_OPSET if opset is None else opset
    if not MIN_OPSET <= opset <= MAX_OPSET:
        raise ConfigError(f"`opset` must be in [{MIN_OPSET}, {MAX_OPSET}], got {opset}")
    check_exportable(model, num_candidates)
    metadata = generator_facts(model, info, num_candidates, source)
    proto = onnx.load_from_string(_trace(model.eval(), opset))
    proto.producer_name, proto.producer_version = "imlectl", __version__
    proto.doc_string = "IMLE generator f(z (N, latent_dim, H), cond (N, C)) -> normalised trajectories (N, H, D)"
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, metadata.to_json()
    onnx.checker.check_model(proto)
    return proto.SerializeToString()


def onnx_planner_from_model(
    model: torch.nn.Module, info: CheckpointInfo, num_candidates: int, cost: NavCostConfig | None = None
) -> OnnxIMLEPlanner | OnnxNavPlanner:
    """An ONNX Runtime planner around a torch generator, exported in memory, on as many threads as torch: a
    navigation generator's `imle` plan with `cost` (imlectl/export/onnx_nav.py), or a Maze2D generator."""
    threads = torch.get_num_threads()
    if info.navigation is not None:
        return OnnxNavPlanner(nav_plan_bytes(model, info, "imle", num_candidates, cost=cost), threads=threads)
    if cost is not None:
        navigation_facts(info)  # ConfigError: not a navigation model
    data = onnx_model_bytes(model, info, num_candidates)
    return OnnxIMLEPlanner(data, num_candidates=num_candidates, threads=threads)


# `--planner imle-onnx`: registered here, beside the export its factory needs (imlectl/planners/registry.py,
# OWNERS); an exported `.onnx` file goes to its planner directly, by its metadata (`build_planner`,
# imlectl/planners/onnx_nav.py `load_onnx_planner`)
ONNX_PLANNER: Final = register_planner(
    PlannerSpec(ONNX_PLANNER_NAME, ("imle",), onnx_planner_from_model, (MAZE2D, NAVIGATION), onnx=True)
)


def _trace(model: IMLEGenerator, opset: int) -> bytes:
    z = torch.zeros(_TRACE_BATCH, model.latent_dim, model.horizon)
    cond = torch.zeros(_TRACE_BATCH, model.condition_dim)
    return traced_onnx(model, {INPUT_LATENTS: z, INPUT_CONDITION: cond}, OUTPUT_TRAJECTORY, opset)


def traced_onnx(module: torch.nn.Module, inputs: dict[str, torch.Tensor], output: str, opset: int) -> bytes:
    """The ONNX model of `module(*inputs.values())` traced by torch.onnx's TorchScript exporter: the inputs
    named by their keys, the output `output`, the first axis of each dynamic (one row per sample)."""
    buffer = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", message=".*legacy TorchScript-based ONNX export.*")
        warnings.filterwarnings("ignore", message="The feature will be removed.*")
        torch.onnx.export(
            module,
            tuple(inputs.values()),
            buffer,
            dynamo=False,
            input_names=list(inputs),
            output_names=[output],
            dynamic_axes={name: {0: "batch"} for name in (*inputs, output)},
            opset_version=opset,
            do_constant_folding=True,
        )
    return buffer.getvalue()
