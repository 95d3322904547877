"""Planners by name, for `imlectl eval --planner` and `imlectl bench --planners`.

`imle-onnx` is the IMLE planner on ONNX Runtime (imlectl/planners/onnx_runtime.py, docs/deploy.md): from an
exported `.onnx` file it runs without torch; from a run folder or a torch network the generator is exported
in memory first (needs the deploy extra either way).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from imlectl.config import check_layout
from imlectl.devices import resolve_device
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.frozen import GRAPHS
from imlectl.models.precision import check_precision, set_precision
from imlectl.models.registry import load_model
from imlectl.models.unet import set_layout
from imlectl.planners.base import Planner
from imlectl.planners.cfm import CFMPlanner
from imlectl.planners.cfm_nav import CFMMPPIPlanner, CFMNavPlanner
from imlectl.planners.cobl import CoBLMPPIPlanner, CoBLPlanner
from imlectl.planners.diffuser import DiffuserPlanner
from imlectl.planners.imle import IMLEPlanner
from imlectl.planners.imle_nav import IMLEMPPIPlanner, NavIMLEPlanner
from imlectl.planners.mppi import MPPIPlanner
from imlectl.planners.straight import StraightPlanner


def _imle_planner(model: nn.Module, info: CheckpointInfo, num_candidates: int, graph: str = "frozen") -> Planner:
    """The Maze2D IMLE planner, or the navigation one for a checkpoint trained on eth-ucy-windows."""
    if info.navigation is not None:
        return NavIMLEPlanner(model, info, num_candidates, graph=graph)
    return IMLEPlanner(model, info, num_candidates, graph=graph)


def _onnx_planner_from_model(model: nn.Module, info: CheckpointInfo, num_candidates: int) -> Planner:
    from imlectl.export.onnx import onnx_planner_from_model

    return onnx_planner_from_model(model, info, num_candidates)


# name -> (model families it plans with, factory(model, info, num_candidates))
PLANNERS: dict[str, tuple[tuple[str, ...], Callable[..., Planner]]] = {
    "imle": (("imle",), _imle_planner),
    "imle-onnx": (("imle",), _onnx_planner_from_model),
    "diffuser": (("diffusion",), DiffuserPlanner),
    "cfm": (("cfm",), CFMPlanner),
    "imle-mppi": (("imle",), IMLEMPPIPlanner),
    "cobl": (("diffusion",), CoBLPlanner),
    "cobl-mppi": (("diffusion",), CoBLMPPIPlanner),
    "cfm-nav": (("cfm",), CFMNavPlanner),
    "cfm-mppi": (("cfm",), CFMMPPIPlanner),
    "straight": ((), lambda model, info, num_candidates: StraightPlanner(num_candidates=num_candidates)),
    "mppi": ((), lambda model, info, num_candidates: MPPIPlanner(num_candidates=num_candidates)),
}
# planners that need no checkpoint (navigation baselines); build_planner(name, None) makes them
CHECKPOINT_FREE_PLANNERS = ("straight", "mppi")
ONNX_PLANNERS = ("imle-onnx",)  # planners that also load an exported .onnx file; float32 only
# planners whose network runs as a frozen graph (imlectl/models/frozen.py) unless built with graph "eager"
FROZEN_GRAPH_PLANNERS = ("imle", "imle-mppi")
DEVICE_PLANNERS = ("imle", "imle-mppi")  # planners whose network can run on another device (imlectl/devices.py)


def check_planner(name: str) -> None:
    """Reject an unknown planner name, listing the known ones."""
    if name not in PLANNERS:
        raise ConfigError(f"unknown --planner {name!r}; known planners: {', '.join(PLANNERS)}")


def build_planner(
    name: str,
    checkpoint: Path | None,
    num_candidates: int | None = None,
    dtype: str = "fp32",
    graph: str = "frozen",
    layout: str = "channels-first",
    device: str = "cpu",
) -> Planner:
    """Load `checkpoint` and wrap it in planner `name`; the checkpoint's family must suit the planner.

    `dtype` "bf16" casts the network's weights to bfloat16 (fast on CPUs with AMX); planners cast their
    inputs to the weights' dtype and their outputs back to float32. "mixed" keeps float32 and multiplies the
    wide convolutions in bfloat16 (imlectl/models/precision.py; time-major layout only). A `.onnx` checkpoint (from
    `imlectl export onnx`) goes to an ONNX planner as it is, without torch. Planners in
    CHECKPOINT_FREE_PLANNERS (straight, mppi) take `checkpoint` None and ignore a given one. `graph` "eager"
    runs the network of a FROZEN_GRAPH_PLANNERS planner as the eager module (others always do). `layout`
    is the network's memory layout (imlectl/models/unet.py; channels-last pays at large batches and in bf16).
    `device` "cuda" runs the network of a DEVICE_PLANNERS planner on the GPU (imlectl/devices.py).
    """
    if name in CHECKPOINT_FREE_PLANNERS:
        _check_options(name, num_candidates, dtype, graph, layout, device)
        return PLANNERS[name][1](None, None, num_candidates)
    if checkpoint is None:
        check_planner(name)
        free = ", ".join(CHECKPOINT_FREE_PLANNERS)
        raise ConfigError(f"--planner {name} needs --checkpoint (only {free} run without one)")
    if Path(checkpoint).suffix == ".onnx":
        check_planner(name)
        if name not in ONNX_PLANNERS:
            raise ConfigError(f"{checkpoint}: an ONNX file; it runs with --planner {' or '.join(ONNX_PLANNERS)}")
        _check_options(name, num_candidates, dtype, graph, layout, device)
        from imlectl.planners.onnx_runtime import OnnxIMLEPlanner

        return OnnxIMLEPlanner(checkpoint, num_candidates=num_candidates, threads=torch.get_num_threads())
    model, info = load_model(checkpoint)
    return wrap_model(
        name, model, info, num_candidates, dtype, source=str(checkpoint), graph=graph, layout=layout, device=device
    )


def wrap_model(
    name: str,
    model: nn.Module,
    info: CheckpointInfo,
    num_candidates: int | None = None,
    dtype: str = "fp32",
    source: str = "model",
    graph: str = "frozen",
    layout: str = "channels-first",
    device: str = "cpu",
) -> Planner:
    """Planner `name` around an already built network (trained, or with random weights for benchmarks)."""
    check_planner(name)
    families, factory = PLANNERS[name]
    _check_options(name, num_candidates, dtype, graph, layout, device)
    model = set_precision(model, dtype, resolve_device(device))
    set_layout(model, layout)
    if info.family not in families:
        raise ConfigError(f"{source}: a {info.family} checkpoint; planner {name!r} needs one of: {', '.join(families)}")
    options = {"graph": graph} if name in FROZEN_GRAPH_PLANNERS else {}
    return factory(model, info, num_candidates or info.run.plan.num_candidates, **options)


def _check_options(
    name: str,
    num_candidates: int | None,
    dtype: str,
    graph: str = "frozen",
    layout: str = "channels-first",
    device: str = "cpu",
) -> None:
    check_layout(layout)
    resolve_device(device)
    if device != "cpu" and name not in DEVICE_PLANNERS:
        raise ConfigError(
            f"planner {name!r} runs on the CPU only; --device {device} works for {', '.join(DEVICE_PLANNERS)}"
        )
    if name in ONNX_PLANNERS and layout != "channels-first":
        raise ConfigError(f"planner {name!r} runs the exported ONNX graph; --layout {layout} is not supported")
    if graph not in GRAPHS:
        raise ConfigError(f"unknown graph {graph!r}; known: {', '.join(GRAPHS)}")
    if num_candidates is not None and num_candidates <= 0:
        raise ConfigError(f"--candidates must be > 0, got {num_candidates}")
    check_precision(dtype, layout)
    if name in ONNX_PLANNERS and dtype != "fp32":
        raise ConfigError(f"planner {name!r} runs the float32 ONNX graph; --dtype {dtype} is not supported")
