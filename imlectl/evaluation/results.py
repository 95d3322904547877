"""The `evaluation` artifact: per-episode table, per-plan latency table, summary, and rollouts for plots.

Files: `episodes.parquet` (episode, return, score, start, target), `latency.parquet` (one row per plan:
generate_ms, refine_ms, select_ms, total_ms), `summary.parquet` (one row), `rollouts.hdf5` (plans (E, H, D),
candidates (E, K, H, D), paths (E, T+1, O), targets (E, 2)).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from imlectl.artifacts import (
    Manifest,
    atomic_directory,
    read_arrays,
    read_manifest,
    read_table,
    write_arrays,
    write_manifest,
    write_table,
)
from imlectl.artifacts.manifest import check_schema
from imlectl.evaluation.maze2d import EpisodeResult
from imlectl.evaluation.stats import latency_summary, mean_and_stderr

EVALUATION_KIND = "evaluation"
EVALUATION_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Evaluation:
    """An evaluation artifact read back."""

    path: Path
    config: dict[str, Any]
    summary: dict[str, Any]
    episodes: pa.Table
    latency: pa.Table
    rollouts: dict[str, np.ndarray]


def summarize(task: str, planner: str, scores: np.ndarray, returns: np.ndarray, plan_ms: np.ndarray) -> dict[str, Any]:
    """Mean and standard error of per-episode scores and returns, and the median / p95 of per-plan ms."""
    score, score_se = mean_and_stderr(np.asarray(scores))
    ret, ret_se = mean_and_stderr(np.asarray(returns))
    return {
        "task": task,
        "planner": planner,
        "episodes": len(scores),
        "score_mean": score,
        "score_se": score_se,
        "return_mean": ret,
        "return_se": ret_se,
        **latency_summary(np.asarray(plan_ms)),
    }


def write_maze2d_evaluation(
    out: Path, results: list[EpisodeResult], config: dict[str, Any], inputs: list[dict[str, str]]
) -> dict[str, Any]:
    """Write the artifact atomically; returns the summary row."""
    summary = summarize(
        config["task"],
        config["planner"],
        np.array([r.score for r in results]),
        np.array([r.total_return for r in results]),
        np.array([r.plan.timings.total_ms for r in results]),
    ) | {"threads": config["threads"]}
    with atomic_directory(Path(out), EVALUATION_KIND, [Path(r["path"]) for r in inputs]) as tmp:
        write_table(
            tmp / "episodes.parquet",
            {
                "episode": [r.episode for r in results],
                "return": [r.total_return for r in results],
                "score": [r.score for r in results],
                "start_x": [float(r.start[0]) for r in results],
                "start_y": [float(r.start[1]) for r in results],
                "target_x": [float(r.target[0]) for r in results],
                "target_y": [float(r.target[1]) for r in results],
            },
        )
        write_table(
            tmp / "latency.parquet",
            {
                "episode": [r.episode for r in results],
                "generate_ms": [r.plan.timings.generate_ms for r in results],
                "refine_ms": [r.plan.timings.refine_ms for r in results],
                "select_ms": [r.plan.timings.select_ms for r in results],
                "total_ms": [r.plan.timings.total_ms for r in results],
            },
        )
        write_table(tmp / "summary.parquet", {k: [v] for k, v in summary.items()})
        write_arrays(
            tmp / "rollouts.hdf5",
            {
                "plans": np.stack([r.plan.trajectory[0] for r in results]),
                "candidates": np.stack([r.plan.candidates[0] for r in results]),
                "paths": np.stack([r.path for r in results]).astype(np.float32),
                "targets": np.stack([r.target for r in results]).astype(np.float32),
            },
        )
        manifest = Manifest(EVALUATION_KIND, EVALUATION_SCHEMA_VERSION, "eval", config | {"summary": summary}, inputs)
        write_manifest(tmp, manifest)
    return summary


def read_evaluation(path: Path) -> Evaluation:
    """Read an evaluation artifact back."""
    path = Path(path)
    manifest = read_manifest(path, EVALUATION_KIND)
    check_schema(path, manifest, EVALUATION_SCHEMA_VERSION)
    return Evaluation(
        path=path,
        config=manifest.config,
        summary=read_table(path / "summary.parquet").to_pylist()[0],
        episodes=read_table(path / "episodes.parquet", required=("episode", "score", "return")),
        latency=read_table(path / "latency.parquet", required=("total_ms",)),
        rollouts=read_arrays(path / "rollouts.hdf5"),
    )
