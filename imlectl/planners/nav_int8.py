"""The navigation generator's int8 calibration (`runtime.dtype` int8 for `imle` and `imle-mppi`).

The conditions are those the planner feeds its generator (`NavIMLEPlanner.condition`): the `nav_condition` of
the checkpoint's layout (imlectl/models/nav_condition.py), built from the ego and neighbour states of training
windows of an `eth-ucy-windows` artifact (its train split; the evaluation scenes are its test split), normalised
by the checkpoint's condition normaliser; the latents are the generator's standard-normal prior. The network is
then quantized by imlectl/planners/int8.py's `int8_network`, as the locomotion generator is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imlectl.artifacts import input_record
from imlectl.datasets.eth_ucy.windows import read_nav_windows
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.nav_condition import nav_condition
from imlectl.planners.int8 import DEFAULT_CALIBRATION_WINDOWS, Calibration
from imlectl.planners.onnx_runtime import INPUT_CONDITION, INPUT_LATENTS

CALIBRATION_SPLIT = "train"  # the windows' split the conditions are drawn from


def nav_calibration(
    path: Path, info: CheckpointInfo, latent_dim: int, count: int = DEFAULT_CALIBRATION_WINDOWS, seed: int = 0
) -> Calibration:
    """{INPUT_LATENTS: (N, latent_dim, H), INPUT_CONDITION: (N, C)} of N = min(count, windows) train windows of
    the eth-ucy-windows artifact `path` drawn without replacement with `seed`, and N standard-normal latents;
    ConfigError for a checkpoint that is not a navigation run or windows of another horizon or time step."""
    if info.navigation is None:
        raise ConfigError(f"a {info.env} checkpoint is not a navigation model; `runtime.dtype` int8 plans navigation")
    layout, normalizer = info.navigation.layout, info.navigation.condition_normalizer
    arrays, _, config = read_nav_windows(path, CALIBRATION_SPLIT)
    if int(config["horizon"]) != layout.horizon or float(config["dt_s"]) != layout.dt_s:
        raise ConfigError(
            f"`calibration` windows have horizon {config['horizon']} at {config['dt_s']} s, the checkpoint "
            f"{layout.horizon} at {layout.dt_s} s"
        )
    rng = np.random.default_rng(seed)
    rows = np.sort(rng.choice(len(arrays["ego/state"]), min(count, len(arrays["ego/state"])), replace=False))
    cond = nav_condition(
        layout,
        arrays["ego/state"][rows],
        arrays["ego/goal"][rows],
        arrays["neighbours/history"][rows, :, -1],
        arrays["neighbours/mask"][rows].astype(bool),
        arrays["ego/history"][rows],
    )
    latents = rng.standard_normal((len(rows), latent_dim, layout.horizon), dtype=np.float32)
    inputs = {INPUT_LATENTS: latents, INPUT_CONDITION: normalizer.normalize(cond).astype(np.float32)}
    record = {"method": "MinMax", "windows": len(rows), "seed": seed, "latents": "standard normal"}
    record |= {"conditions": f"nav_condition of {CALIBRATION_SPLIT} windows", "source": input_record(path)}
    return Calibration(inputs, record)
