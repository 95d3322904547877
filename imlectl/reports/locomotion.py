"""D4RL locomotion evaluations in a report: the score table of the paper's Table I and the episodes' outcomes.

Published references: paper Table I (Diffuser's scores as the paper quotes them, and the paper's IMLE with
exponential reward weights), keyed by (dataset level, env family).
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from imlectl.errors import ArtifactError  # noqa: E402
from imlectl.evaluation.results import Evaluation  # noqa: E402
from imlectl.evaluation.summaries import LocomotionSummary  # noqa: E402

# (dataset level, env family) -> (Diffuser, paper's IMLE + exp RW): paper Table I
LOCOMOTION_PUBLISHED: Final[dict[tuple[str, str], tuple[float, float]]] = {
    ("medium-expert", "halfcheetah"): (88.9, 91.9),
    ("medium-expert", "hopper"): (103.3, 104.2),
    ("medium-expert", "walker2d"): (106.9, 107.9),
    ("medium", "halfcheetah"): (42.8, 43.1),
    ("medium", "hopper"): (74.3, 85.0),
    ("medium", "walker2d"): (79.6, 78.3),
    ("medium-replay", "halfcheetah"): (37.7, 39.5),
    ("medium-replay", "hopper"): (93.6, 85.0),
    ("medium-replay", "walker2d"): (70.6, 69.7),
}


def dataset_level(dataset: str) -> str:
    """The D4RL level of a dataset env name: "hopper-medium-expert-v2" -> "medium-expert"."""
    parts = dataset.split("-")
    return "-".join(p for p in parts[1:] if not (p.startswith("v") and p[1:].isdigit()))


def locomotion_table(evaluations: list[Evaluation]) -> str:
    """One Markdown row per evaluation with the published scores of its dataset beside it."""
    lines = [
        "| env | dataset | planner | checkpoint step | episodes | score (± s.e.) | mean length | Diffuser "
        "(published) | IMLE (paper) | plan latency median / p95 (ms) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for ev in evaluations:
        s, c = ev.summary, ev.config
        level = dataset_level(str(c["dataset"]))
        if not isinstance(s, LocomotionSummary):
            raise ArtifactError(f"{ev.path}: a {s.task} evaluation, not a locomotion one")
        published = LOCOMOTION_PUBLISHED.get((level, s.task))
        diffuser, paper = ("–", "–") if published is None else (f"{v:.1f}" for v in published)
        lines.append(
            f"| {s.task} | {level} | {s.planner} | {c['checkpoint_step']} | {s.episodes} | "
            f"{s.score_mean:.1f} ± {s.score_se:.1f} | {s.steps_mean:.0f} | {diffuser} | {paper} | "
            f"{s.latency_median_ms:.1f} / {s.latency_p95_ms:.1f} |"
        )
    return "\n".join(lines)


def plot_episode_outcomes(evaluations: list[Evaluation], out: Path) -> Path:
    """Each episode's return against its length, one colour per evaluation: short episodes are falls."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for ev in evaluations:
        returns = ev.episodes.column("return").to_pylist()
        steps = ev.episodes.column("steps").to_pylist()
        ax.scatter(steps, returns, s=18, alpha=0.8, label=f"{ev.summary.task} · {ev.summary.planner}")
    ax.set_xlabel("episode length (env steps; the env ends an episode when the robot falls)")
    ax.set_ylabel("episode return")
    ax.set_title("Locomotion episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
