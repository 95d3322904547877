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

from imlectl.artifacts import read_arrays, read_manifest, read_table
from imlectl.artifacts.manifest import check_schema
from imlectl.envs.maze2d.layouts import position_cells
from imlectl.evaluation.artifact import (
    LATENCY_FILE,
    ROLLOUTS_FILE,
    plan_stages,
    read_summary,
    stage_columns,
    write_evaluation,
)
from imlectl.evaluation.kinds import (
    LOCOMOTION_EVALUATION_KIND,
    MAZE2D_EVALUATION_KIND,
    MAZE2D_EVALUATION_SCHEMA_VERSION,
)
from imlectl.evaluation.maze2d import EpisodeResult
from imlectl.evaluation.stats import mean_and_stderr
from imlectl.evaluation.summaries import LocomotionSummary, Maze2DSummary, episode_statistics

START_CELLS_FILE = "start_cells.parquet"
START_CELL_COLUMNS = ("start_row", "start_col", "episodes", "score_mean", "score_se", "return_mean", "zero_return")


@dataclass(frozen=True)
class Evaluation:
    """A Maze2D or locomotion evaluation artifact read back."""

    path: Path
    config: dict[str, Any]
    summary: Maze2DSummary | LocomotionSummary
    episodes: pa.Table
    latency: pa.Table
    rollouts: dict[str, np.ndarray]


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
) -> Maze2DSummary:
    """Write the artifact atomically; returns its summary."""
    plan_ms = np.array([plan_stages(r.plan.timings) for r in results]).reshape(-1, 4)
    summary = Maze2DSummary(
        task=config["task"],
        planner=config["planner"],
        **episode_statistics(
            np.array([r.score for r in results]), np.array([r.total_return for r in results]), plan_ms[:, 3]
        ),
        threads=config["threads"],
    )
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
    write_evaluation(
        out,
        (MAZE2D_EVALUATION_KIND, MAZE2D_EVALUATION_SCHEMA_VERSION),
        config,
        summary,
        inputs,
        tables={
            "episodes.parquet": episodes,
            START_CELLS_FILE: start_cell_scores(episodes),
            LATENCY_FILE: {"episode": [r.episode for r in results], **stage_columns(plan_ms)},
        },
        rollouts={
            "plans": np.stack([r.plan.trajectory[0] for r in results]),
            "candidates": np.stack([r.plan.candidates[0] for r in results]),
            "paths": np.stack([r.path for r in results]).astype(np.float32),
            "targets": np.stack([r.target for r in results]).astype(np.float32),
        },
    )
    return summary


def read_evaluation(path: Path) -> Evaluation:
    """Read a Maze2D or locomotion evaluation artifact back; ArtifactError for any other kind."""
    path = Path(path)
    manifest = read_manifest(path, (MAZE2D_EVALUATION_KIND, LOCOMOTION_EVALUATION_KIND))
    check_schema(path, manifest)
    return Evaluation(
        path=path,
        config=manifest.config,
        summary=read_summary(path, Maze2DSummary if manifest.kind == MAZE2D_EVALUATION_KIND else LocomotionSummary),
        episodes=read_table(path / "episodes.parquet", required=("episode", "score", "return")),
        latency=read_table(path / LATENCY_FILE, required=("total_ms",)),
        rollouts=read_arrays(path / ROLLOUTS_FILE),
    )
