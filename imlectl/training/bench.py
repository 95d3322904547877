"""`imlectl bench --train`: training steps/s of a preset, timed through the real training loop.

Method (docs/benchmarks.md "Training speed"): `warmup` steps, then `steps` timed steps per precision, each step's
wall time from the loop's own step callback; the data is a windows artifact or freshly generated Maze2D.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imlectl.config import RunConfig
from imlectl.datasets.maze2d.generate import generate_maze2d
from imlectl.datasets.windows import WindowSet, build_windows
from imlectl.errors import ConfigError
from imlectl.families import family_config
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.registry import build_model
from imlectl.training.data import WindowTensors
from imlectl.training.families import build_objective
from imlectl.training.loop import LoopCallbacks, run_loop
from imlectl.training.run import configure_network, training_data


def bench_training(
    preset: str,
    family: str,
    precisions: list[str],
    *,
    steps: int,
    warmup: int,
    seed: int,
    overrides: list[str] | None = None,
    data: Path | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Training steps/s of a preset, per precision, timed through the real loop.

    The data: a windows artifact `data` (D4RL-format or eth-ucy-windows, as `imlectl train --data`), or else
    freshly generated Maze2D data of the preset's maze. `overrides` are `section.key=value` changes to the
    preset, as `imlectl train --set`; the preset name is resolved for `family` as `imlectl train` does
    (`family_config`: `--model cfm --preset nav-h20` is cfm-nav-h20).
    """
    if steps <= 0 or warmup < 0:
        raise ConfigError(f"`steps` must be > 0 and `warmup` >= 0, got {steps} and {warmup}")
    base = family_config(family, preset, overrides)
    tensors, facts = training_data(Path(data), base, family) if data is not None else _generated_maze2d(base, seed)
    results = []
    for precision in precisions:
        total = warmup + steps
        config = family_config(
            family,
            preset,
            [*(overrides or []), f"train.precision={precision}", f"train.steps={total}", f"train.log_every={total}"],
        )
        info = CheckpointInfo(run=config, family=family, **facts, step=0, seed=seed, data_sha256="")
        torch.manual_seed(seed)
        model = build_model(info)
        configure_network(model, config.train)
        objective = build_objective(family, model, tensors, config)
        stamps: list[float] = []

        def tick(_: int, stamps: list[float] = stamps) -> None:
            stamps.append(time.perf_counter())
            if progress:
                progress(1)

        start = time.perf_counter()
        run_loop(
            model, objective, config.train, torch.Generator().manual_seed(seed), LoopCallbacks(lambda s: None, tick)
        )
        durations = np.diff([start, *stamps])[warmup:]
        results.append(
            {
                "preset": preset,
                "family": family,
                "precision": config.train.precision,  # "auto" resolved
                "steps": len(durations),
                "median_step_ms": float(np.median(durations) * 1e3),
                "steps_per_s": float(len(durations) / durations.sum()),
            }
        )
    return results


def _generated_maze2d(config: RunConfig, seed: int) -> tuple[Any, dict[str, Any]]:
    """20,000 steps of the preset's maze from D4RL's generator, as resident windows and checkpoint facts."""
    maze = config.task.name.removeprefix("maze2d-")
    built = build_windows(generate_maze2d(maze, 20_000, seed), f"maze2d-{maze}-v1", config.task.horizon, stride=1)
    windows = WindowSet(
        built["rows"], built["starts"], config.task.horizon, built["observation_dim"], built["normalizer"], "bench"
    )
    facts = {
        "env": "bench",
        "observation_dim": windows.observation_dim,
        "transition_dim": windows.transition_dim,
        "condition_dim": windows.condition_dim,
        "normalizer": windows.normalizer,
    }
    return WindowTensors.from_windows(windows), facts
