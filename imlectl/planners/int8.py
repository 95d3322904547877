"""int8 networks of the torch planners (`runtime.dtype` int8): a network's forward on ONNX Runtime's int8 graph.

The planner keeps its torch code (latents, normalisation, scoring, the choice); only its network's forward is
replaced by a callable that runs ONNX Runtime's static QDQ int8 quantization (imlectl/export/quantize.py) of the
network's float32 channels-first ONNX export, built in memory. The quantizer is the export layer's:
imlectl/export/int8_network.py registers it (`register_quantizer`), and this module names that module
(QUANTIZER_OWNER) and imports it when an int8 network is first asked for, as the planner registry imports its
owners, so the planners import no export code.

Calibration (MinMax ranges) takes the inputs a plan feeds the generator (`Calibration`): standard-normal latents
and the conditions of a run's training windows (`windows_calibration`, drawn as `export onnx --quantize int8`
draws them), or conditions of the caller's (`bench --task loco`: hopper states, imlectl/evaluation/bench_loco.py;
the navigation generator: imlectl/planners/nav_int8.py).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Protocol

import numpy as np
import torch
from torch import nn

from imlectl.artifacts import input_record
from imlectl.datasets.windows import WindowSet, load_windows
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.precision import INT8
from imlectl.planners.onnx_runtime import INPUT_CONDITION, INPUT_LATENTS

DEFAULT_CALIBRATION_WINDOWS: Final = 256  # calibration rows drawn from training windows
QUANTIZER_OWNER: Final = "imlectl.export.int8_network"  # the module that registers the quantizer


class Int8Network(Protocol):
    """A network's forward on its int8 graph: torch tensors in (as the torch forward takes them), float32 out."""

    record: dict[str, Any]  # what was quantized and how (imlectl/export/quantize.py `qdq_record`)

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor: ...


# quantizer(module, inputs, calibration): `module`'s Int8Network, calibrated on `inputs` (its forward's arguments
# by name, in order, one row per sample) that `calibration` (a JSON record) describes
Quantizer = Callable[[nn.Module, dict[str, torch.Tensor], dict[str, Any]], Int8Network]
_QUANTIZERS: dict[str, Quantizer] = {}  # by precision: INT8's, registered by QUANTIZER_OWNER


def register_quantizer(quantizer: Quantizer) -> Quantizer:
    """Make `quantizer` the one `int8_network` calls (QUANTIZER_OWNER registers it when imported)."""
    _QUANTIZERS[INT8] = quantizer
    return quantizer


def int8_network(module: nn.Module, inputs: dict[str, torch.Tensor], calibration: dict[str, Any]) -> Int8Network:
    """`module`'s forward on its int8 graph, calibrated on `inputs` (described by the record `calibration`);
    ConfigError where the deploy extra (onnx, onnxruntime) is missing."""
    importlib.import_module(QUANTIZER_OWNER)
    return _QUANTIZERS[INT8](module, inputs, calibration)


def calibrated_network(module: nn.Module, calibration: Calibration) -> Int8Network:
    """`int8_network` of `module` calibrated on the inputs of `calibration`, described by its record."""
    tensors = {key: torch.from_numpy(x) for key, x in calibration.inputs.items()}
    return int8_network(module, tensors, calibration.record)


@dataclass(frozen=True)
class Calibration:
    """A generator's calibration inputs, one row per sample, and the record of how they were drawn."""

    # {INPUT_LATENTS: (N, latent_dim, H) standard normal, INPUT_CONDITION: (N, C) normalised}, float32
    inputs: dict[str, np.ndarray]
    record: dict[str, Any]  # method, rows, seed, latents, and where the conditions came from


def calibration_inputs(
    windows: WindowSet, info: CheckpointInfo, latent_dim: int, count: int, seed: int
) -> dict[str, np.ndarray]:
    """{INPUT_LATENTS: (N, latent_dim, H), INPUT_CONDITION: (N, C)}: the normalised condition (start, and goal
    where the windows have one) of N = min(count, windows) windows drawn without replacement, and N
    standard-normal latents, all from `seed`; ConfigError for windows the checkpoint was not trained on."""
    if windows.env != info.env:
        raise ConfigError(f"`calibration` holds {windows.env} windows, the checkpoint was trained on {info.env}")
    if windows.horizon != info.run.task.horizon or windows.condition_dim != info.condition_dim:
        raise ConfigError(
            f"`calibration` windows have horizon {windows.horizon} and conditions of {windows.condition_dim}, "
            f"the checkpoint {info.run.task.horizon} and {info.condition_dim}"
        )
    rng = np.random.default_rng(seed)
    starts = np.sort(rng.choice(windows.starts, min(count, len(windows.starts)), replace=False))
    obs = windows.observation_dim
    first = windows.trajectories[starts, :obs]
    cond = (
        first
        if windows.conditioning == "start"
        else np.concatenate([first, windows.trajectories[starts + windows.horizon - 1, :obs]], 1)
    )
    latents = rng.standard_normal((len(starts), latent_dim, windows.horizon), dtype=np.float32)
    return {INPUT_LATENTS: latents, INPUT_CONDITION: cond.astype(np.float32)}


def windows_calibration(
    path: Path, info: CheckpointInfo, latent_dim: int, count: int = DEFAULT_CALIBRATION_WINDOWS, seed: int = 0
) -> Calibration:
    """The calibration of `calibration_inputs` on the windows artifact `path` (the run's training windows)."""
    inputs = calibration_inputs(load_windows(path), info, latent_dim, count, seed)
    rows = len(inputs[INPUT_CONDITION])
    record = {"method": "MinMax", "windows": rows, "seed": seed, "latents": "standard normal"}
    return Calibration(inputs, record | {"source": input_record(path)})
