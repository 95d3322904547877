"""The `maze2d-evaluation` artifact: per-episode table, per-plan latency table, summary, and rollouts for plots.

`read_evaluation` reads it and the `locomotion-evaluation` artifact (locomotion.py), which share these files.

Files: `episodes.parquet` (episode, return, score, start, target), `start_cells.parquet` (the score by the maze
cell the episode starts in), `latency.parquet` (one row per plan: generate_ms, refine_ms, select_ms, total_ms),
`summary.parquet` (one row), `rollouts.hdf5` (plans (E, H, D), candidates (E, K, H, D), paths (E, T+1, O),
targets (E, 2)).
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
from imlectl.envs.maze2d.layouts import position_cells
from imlectl.evaluation.kinds import (
    LOCOMOTION_EVALUATION_KIND,
    MAZE2D_EVALUATION_KIND,
    MAZE2D_EVALUATION_SCHEMA_VERSION,
)
from imlectl.evaluation.maze2d import EpisodeResult
from imlectl.evaluation.stats import latency_summary, mean_and_stderr

START_CELLS_FILE = "start_cells.parquet"
START_CELL_COLUMNS = ("start_row", "start_col", "episodes", "score_mean", "score_se", "return_mean", "zero_return")


@dataclass(frozen=True)
class Evaluation:
    """A Maze2D or locomotion evaluation artifact read back."""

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


def start_cell_scores(episodes: pa.Table) -> pa.Table:
    """The score by start cell of a Maze2D episodes table: one row per (start_row, start_col) with its episodes,
    score mean and s.e., mean return and the count of episodes that never reached the goal (return 0)."""
    starts = np.stack([episodes.column(f"start_{axis}").to_numpy() for axis in ("x", "y")], axis=1)
    cells = position_cells(starts)
    scores = episodes.column("score").to_numpy()
    returns = episodes.column("return").to_numpy()
    keys = sorted({(int(r), int(c)) for r, c in cells})
    columns: dict[str, list] = {name: [] for name in START_CELL_COLUMNS}
    for row, col in keys:
        keep = (cells[:, 0] == row) & (cells[:, 1] == col)
        mean, se = mean_and_stderr(scores[keep])
        values = (row, col, int(keep.sum()), mean, se, float(returns[keep].mean()), int((returns[keep] == 0).sum()))
        for name, value in zip(START_CELL_COLUMNS, values, strict=True):
            columns[name].append(value)
    return pa.table(columns)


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
    episodes = pa.table(
        {
            "episode": [r.episode for r in results],
            "return": [r.total_return for r in results],
            "score": [r.score for r in results],
            "start_x": [float(r.start[0]) for r in results],
            "start_y": [float(r.start[1]) for r in results],
            "target_x": [float(r.target[0]) for r in results],
            "target_y": [float(r.target[1]) for r in results],
        }
    )
    with atomic_directory(Path(out), MAZE2D_EVALUATION_KIND, [Path(r["path"]) for r in inputs]) as tmp:
        write_table(tmp / "episodes.parquet", episodes)
        write_table(tmp / START_CELLS_FILE, start_cell_scores(episodes))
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
        manifest = Manifest(
            MAZE2D_EVALUATION_KIND, MAZE2D_EVALUATION_SCHEMA_VERSION, "eval", config | {"summary": summary}, inputs
        )
        write_manifest(tmp, manifest)
    return summary


def read_evaluation(path: Path) -> Evaluation:
    """Read a Maze2D or locomotion evaluation artifact back; ArtifactError for any other kind."""
    path = Path(path)
    manifest = read_manifest(path, (MAZE2D_EVALUATION_KIND, LOCOMOTION_EVALUATION_KIND))
    check_schema(path, manifest)
    return Evaluation(
        path=path,
        config=manifest.config,
        summary=read_table(path / "summary.parquet").to_pylist()[0],
        episodes=read_table(path / "episodes.parquet", required=("episode", "score", "return")),
        latency=read_table(path / "latency.parquet", required=("total_ms",)),
        rollouts=read_arrays(path / "rollouts.hdf5"),
    )
