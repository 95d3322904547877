"""Navigation report parts: the paper's Table IV layout and a PNG per sampled scene.

Table IV (imle_gmpc.tex V-B): planners side by side as columns; one block of rows per collision radius
(collision rate %, goal error m, smoothness m/s, jerk m/s^3), then sampling frequency and latency. Each radius
block is filled from the evaluations run at that radius (the safety radius of the cost and the collision
radius are the same, as in the paper); a missing (planner, radius) pair shows "-". The best value of each
row is bold. Latency rows come from the 0.5 m evaluations when there are any. A closed-loop evaluation is its
own column, labelled with its replanning rate. `scene_breakdown_table` splits the collision rates by UCY
recording (zara01, zara02 and the far denser students001/003), where the evaluation set's difficulty differs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from imlectl.evaluation.navigation import NavigationEvaluation, read_navigation_evaluation  # noqa: E402
from imlectl.evaluation.summaries import NavigationSummary  # noqa: E402

# the paper's Table IV order: baselines, then IMLE
PLANNER_ORDER: Final[tuple[str, ...]] = (
    "straight", "mppi", "cobl", "cobl-mppi", "cfm", "cfm-mppi", "imle", "imle-mppi",
)  # fmt: skip
PROPOSAL_NOTES: Final[dict[str, str]] = {"joint": "one softmax over all samples", "best": "MPPI from the best proposal"}
TABLE_RADII_M: Final[tuple[float, ...]] = (0.5, 0.7)


@dataclass(frozen=True)
class MetricRow:
    """A row of the table: its label, the summary's value (times `scale`), its format, whether lower is better
    and whether the best value is bold."""

    label: str
    value: Callable[[NavigationSummary], float]
    scale: float
    fmt: str
    lower: bool
    bold: bool = True


METRIC_ROWS: Final[tuple[MetricRow, ...]] = (
    MetricRow("Collision rate (%) ↓", lambda s: s.collision_rate, 100.0, "{:.2f}", True),
    MetricRow("Goal error (m) ↓", lambda s: s.goal_error_m, 1.0, "{:.3f}", True),
    MetricRow("Smoothness (m/s) ↓", lambda s: s.smoothness_mps, 1.0, "{:.3f}", True),
    MetricRow("Jerk (m/s³) ↓", lambda s: s.jerk_mps3, 1.0, "{:.3f}", True),
)
SPEED_ROWS: Final[tuple[MetricRow, ...]] = (
    MetricRow("Plans per second (CPU) ↑", lambda s: s.plans_per_s, 1.0, "{:.2f}", False),
    MetricRow("Latency median (ms) ↓", lambda s: s.latency_median_ms, 1.0, "{:.2f}", True),
    MetricRow("Latency p99 (ms) ↓", lambda s: s.latency_p99_ms, 1.0, "{:.2f}", True, bold=False),
    MetricRow("Generate (ms, median)", lambda s: s.generate_ms, 1.0, "{:.2f}", True, bold=False),
    MetricRow("Refine (ms, median)", lambda s: s.refine_ms, 1.0, "{:.2f}", True, bold=False),
    MetricRow("Select (ms, median)", lambda s: s.select_ms, 1.0, "{:.2f}", True, bold=False),
)


def _ordered(planners: set[str]) -> list[str]:
    """Column labels in PLANNER_ORDER by their planner (open loop before closed loop), then the others sorted."""

    def key(label: str) -> tuple[int, str]:
        base = label.split(" (")[0]
        return (PLANNER_ORDER.index(base) if base in PLANNER_ORDER else len(PLANNER_ORDER), label)

    return sorted(planners, key=key)


def _row(label: str, values: list[float | None], fmt: str, lower: bool, bold: bool = True) -> str:
    known = [v for v in values if v is not None]
    best = (min(known) if lower else max(known)) if known and bold else None
    cells = []
    for value in values:
        if value is None:
            cells.append("-")
        else:
            text = fmt.format(value)
            cells.append(f"**{text}**" if best is not None and value == best and len(known) > 1 else text)
    return f"| {label} | " + " | ".join(cells) + " |"


def planner_label(summary: NavigationSummary) -> str:
    """The column name of an evaluation: its planner, with the replanning rate when it ran closed loop, `replan`
    when it replanned at every data step, the scene options that are not the defaults (full tracks only,
    pedestrians seen one step ahead, a start at rest, windows with all neighbours or without the start filter)
    and a proposal rule of MPPI other than per-proposal."""
    notes = [f"closed loop {float(summary.rate_hz or 0.0):g} Hz"] if summary.closed_loop else []
    if summary.protocol == "replan":
        notes.append("replan")
    if summary.pedestrians != "present":
        notes.append(f"{summary.pedestrians} pedestrians")
    if summary.observe != "current":
        notes.append("pedestrians seen at t + dt")
    if summary.start != "recorded":
        notes.append("start at rest")
    if summary.neighbours != "capped":
        notes.append("all neighbours")
    if summary.eval_filter != "clear-start":
        notes.append("any start")
    if summary.mppi_proposals not in (None, "per-proposal"):
        notes.append(PROPOSAL_NOTES[summary.mppi_proposals])
    return summary.planner + (f" ({', '.join(notes)})" if notes else "")


def _read(evaluations: Sequence[Path | NavigationEvaluation]) -> list[NavigationEvaluation]:
    return [e if isinstance(e, NavigationEvaluation) else read_navigation_evaluation(e) for e in evaluations]


def navigation_table(evaluations: Sequence[Path | NavigationEvaluation]) -> str:
    """Markdown table in the layout of the paper's Table IV from navigation evaluation artifacts."""
    by_key: dict[tuple[str, float], NavigationSummary] = {}
    for e in _read(evaluations):
        by_key[(planner_label(e.summary), round(float(e.summary.radius_m), 6))] = e.summary
    planners = _ordered({p for p, _ in by_key})
    radii = sorted({r for _, r in by_key} | set(TABLE_RADII_M))
    lines = ["| Metric | " + " | ".join(planners) + " |", "|---|" + "---|" * len(planners)]
    for radius in radii:
        if not any((p, radius) in by_key for p in planners):
            continue
        lines.append(f"| **Collision radius = {radius:g} m** |" + " |" * len(planners))
        for row in METRIC_ROWS:
            values = [row.value(by_key[(p, radius)]) * row.scale if (p, radius) in by_key else None for p in planners]
            lines.append(_row(row.label, values, row.fmt, row.lower))
    speed_radius = 0.5 if any((p, 0.5) in by_key for p in planners) else radii[0]
    lines.append("| **Speed** |" + " |" * len(planners))
    for row in SPEED_ROWS:
        values = []
        for p in planners:
            summary = by_key.get((p, speed_radius)) or next((s for (q, _), s in by_key.items() if q == p), None)
            values.append(None if summary is None else row.value(summary) * row.scale)
        lines.append(_row(row.label, values, row.fmt, row.lower, bold=row.bold))
    batches = sorted({int(s.batch) for s in by_key.values()})
    scenes = sorted({int(s.scenes) for s in by_key.values()})
    lines.append("")
    lines.append(
        f"UCY scenes: {', '.join(map(str, scenes))}; trajectory samples per plan: {', '.join(map(str, batches))}; "
        "collision rate at the radius of each block (also the cost's safety radius)."
    )
    return "\n".join(lines) + "\n"


def scene_breakdown_table(evaluations: Sequence[Path | NavigationEvaluation], radius: float = 0.5) -> str:
    """Collision rate (%) at `radius` per UCY recording (rows) and evaluation (columns), with scene counts."""
    key = f"collision_{radius:.1f}".replace(".", "p") + "m"
    columns: dict[str, dict[str, tuple[float, int]]] = {}
    for e in _read(evaluations):
        if key not in e.scenes.column_names:
            continue
        names = np.asarray(e.scenes.column("scene").to_pylist())
        hits = np.asarray(e.scenes.column(key).to_pylist(), dtype=bool)
        label = f"{planner_label(e.summary)}, cost r {float(e.summary.radius_m):g} m"
        columns[label] = {n: (float(hits[names == n].mean() * 100.0), int((names == n).sum())) for n in set(names)}
    if not columns:
        return ""
    recordings = sorted({n for c in columns.values() for n in c})
    labels = list(columns)
    lines = ["| recording (scenes) | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    for name in recordings:
        count = max(c[name][1] for c in columns.values() if name in c)
        cells = [f"{columns[label][name][0]:.1f}" if name in columns[label] else "-" for label in labels]
        lines.append(f"| {name} ({count}) | " + " | ".join(cells) + " |")
    lines += ["", f"Collision rate (%) at {radius:g} m per UCY recording; cost r: the planning cost's safety radius."]
    return "\n".join(lines) + "\n"


def plot_navigation_scenes(evaluation: Path, out_dir: Path, *, count: int = 4, seed: int = 0) -> list[Path]:
    """A PNG per scene for `count` scenes drawn with `seed`: pedestrians, candidates, chosen plan, robot path."""
    e = read_navigation_evaluation(evaluation)
    roll = e.rollouts
    total = len(roll["window_id"])
    picks = np.sort(np.random.default_rng(seed).choice(total, size=min(count, total), replace=False))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    radius = float(e.config["radius_m"])
    written = []
    for i in picks:
        fig, ax = plt.subplots(figsize=(5, 5))
        peds, mask = roll["pedestrians"][i], roll["pedestrian_mask"][i]
        for m in range(peds.shape[0]):
            if not mask[m].any():
                continue
            known = peds[m, mask[m], :2]
            ax.plot(known[:, 0], known[:, 1], "-", color="tab:blue", lw=0.8, alpha=0.7)
            ax.add_patch(Circle(known[0], radius, color="tab:blue", alpha=0.25))
        for candidate in roll["candidates"][i]:
            ax.plot(candidate[:, 0], candidate[:, 1], "-", color="0.6", lw=0.5, alpha=0.5)
        start = roll["start_states"][i, :2]
        plan = np.concatenate([start[None], roll["plans"][i, :, :2]])
        path = roll["paths"][i]
        ax.plot(plan[:, 0], plan[:, 1], "--", color="tab:red", lw=1.5, label="chosen plan")
        ax.plot(path[:, 0], path[:, 1], "-", color="tab:orange", lw=1.5, label="robot path")
        ax.plot(*start, "o", color="tab:orange", ms=6)
        ax.plot(*roll["goals"][i], "*", color="tab:green", ms=12, label="goal")
        ax.plot([], [], "-", color="tab:blue", label="pedestrians (ground truth)")
        ax.set_aspect("equal")
        ax.legend(loc="best", fontsize=7)
        ax.set_title(f"{e.config['planner']}, r {radius:g} m, window {int(roll['window_id'][i])}", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        target = out_dir / f"{e.config['planner']}-r{radius:g}-window{int(roll['window_id'][i])}.png"
        fig.savefig(target, dpi=100, bbox_inches="tight")
        plt.close(fig)
        written.append(target)
    return written
