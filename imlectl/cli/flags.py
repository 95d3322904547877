"""Config keys as the flags the user typed: the one table that turns a library error's keys into flags.

Library errors name config keys in backticks (imlectl/errors.py: "`cost.radius` must be > 0"); `message`
writes each key of this table as its flag ("--radius must be > 0") and any other key as it is (a preset key
such as `train.lr` is set with `--set train.lr=...`, so its name is what the user wrote).
"""

from __future__ import annotations

from typing import Final

from imlectl.errors import ImlectlError

FLAGS: Final[dict[str, str]] = {
    # every command
    "out": "--out",
    "seed": "--seed",
    "overrides": "--set",
    "preset": "--preset",
    "data": "--data",
    "checkpoint": "--checkpoint",
    "resume": "--resume",
    "steps": "--steps",
    "horizon": "--horizon",
    "dt": "--dt",
    "model": "--model",
    "num_candidates": "--candidates",
    # a planner's network (imlectl/models/runtime.py)
    "runtime.dtype": "--dtype",
    "runtime.graph": "--graph",
    "runtime.layout": "--layout",
    "runtime.device": "--device",
    # eval
    "task": "--task",
    "planner": "--planner",
    "episodes": "--episodes",
    "max_steps": "--max-steps",
    "value": "--value",
    "workers": "--workers",
    "candidates": "--candidates",
    "multi_task": "--multi-task",
    "radius": "--radius",
    "scenes": "--scenes",
    "cost.radius": "--radius",
    "protocol": "--protocol",
    "closed_loop": "--closed-loop",
    "rate": "--rate",
    "max_request_bytes": "--max-request-bytes",
    "metrics_every": "--metrics-every",
    "pedestrians": "--pedestrians",
    "observe": "--observe",
    "start": "--start",
    "cost": "--cost",
    "mppi": "--mppi",
    "mppi.num_samples": "--mppi num_samples",
    "mppi.proposals": "--mppi proposals",
    # bench
    "planners": "--planners",
    "repeats": "--repeats",
    "warmup": "--warmup",
    "burst": "--burst",
    "reference": "--reference",
    "graph": "--graph",
    "layout": "--layout",
    "device": "--device",
    "dtype": "--dtype",
    # data prepare (D4RL windows and eth-ucy)
    "stride": "--stride",
    "normalizer": "--normalizer",
    "termination_penalty": "--termination-penalty",
    "split_at_goal_exit": "--split-at-goal-exit",
    "train_scenes": "--train",
    "test_scenes": "--test",
    "dt_s": "--dt",
    "history": "--history",
    "augment": "--augment",
    "smooth_prob": "--smooth-prob",
    "eval_scenes": "--eval-scenes",
    "eval_filter": "--eval-filter",
    "eval_start_clearance_m": "--eval-start-clearance",
    "neighbours": "--neighbours",
    "neighbour_radius_m": "--radius-neighbours",
    "max_neighbours": "--max-neighbours",
    # data generate / download
    "policy": "--policy",
    "url": "--url",
    # weights
    "scheme": "--scheme",
    "beta": "--beta",
    "clip": "--clip",
    # diagnose
    "windows": "--windows",
    "weights": "--weights",
    # export onnx
    "opset": "--opset",
    "quantize": "--quantize",
    "calibration": "--calibration",
    "calibration_windows": "--calibration-windows",
    # sweep run
    "imlectl": "--imlectl",
    "cpus": "--cpus",
    "address": "--address",
    "seeds": "--seeds",
}


def flag(key: str) -> str:
    """The flag of config key `key`, or the key itself where no flag sets it alone (a preset key)."""
    return FLAGS.get(key, key)


def message(error: ImlectlError) -> str:
    """The error's message as the command line says it: every config key named as its flag."""
    return error.render(flag)
