"""Our navigation evaluations beside the paper's Table IV, Table V and appendix H 40 / H 80 tables.

One Markdown table per paper table (imlectl/reports/references.py `NAV_PAPER_TABLES`) whose horizon some
evaluation has: each paper row (a planner column of the paper) is followed by our evaluations of the planner we
read it as, at that horizon and, where the paper gives a collision radius, at that cost radius (cost and
collision radius alike, as in `navigation_table`). The appendix tables give no radius: our rows there are at
each evaluation's cost radius. The "made by" column says what produced each row: for ours, the protocol, the
scene options, the windows' options, MPPI's proposal rule, the cost radius, the scenes and the batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from imlectl.evaluation.navigation import NavigationEvaluation, read_navigation_evaluation
from imlectl.reports.references import NAV_PAPER_TABLES, PaperNavTable

HEADER: Final[str] = (
    "| planner | row | made by | collision (%) ↓ | goal error (m) ↓ | smoothness (m/s) ↓ | jerk (m/s³) ↓ "
    "| plans/s (CPU) ↑ |"
)
FORMATS: Final[tuple[str, ...]] = ("{:.2f}", "{:.3f}", "{:.3f}", "{:.3f}", "{:.2f}")  # the metric columns of HEADER


def made_by(config: dict[str, Any]) -> str:
    """What made an evaluation's numbers, from its config: protocol; scene options; windows' options; MPPI's
    proposal rule, noise sigma and temperature; cost radius; scenes and batch. Evaluations written before an
    option existed had its default (the caps of those windows are then not in the config)."""
    protocol = config.get("protocol", "open-loop")
    if config.get("closed_loop"):
        protocol = f"closed loop {float(config['rate_hz']):g} Hz"
    seen = "t + dt" if config.get("observe") == "next" else "t"
    parts = [protocol, f"pedestrians {config.get('pedestrians', 'present')}, seen at {seen}"]
    parts.append(f"start {config.get('start', 'recorded')}")
    if config.get("neighbours") == "all":
        parts.append("all neighbours")
    elif config.get("max_neighbours") is not None:
        parts.append(f"{config['max_neighbours']} nearest within {config['neighbour_radius_m']:g} m")
    else:
        parts.append("capped neighbours")
    if config.get("eval_filter") == "none":
        parts.append("no start filter")
    elif config.get("eval_start_clearance_m") is not None:
        parts.append(f"start clear by {config['eval_start_clearance_m']:g} m")
    else:
        parts.append("clear start")
    if config.get("mppi_proposals") is not None:
        parts.append(f"MPPI {config['mppi_proposals']}")
    if config.get("mppi"):
        mppi = config["mppi"]
        parts.append(f"MPPI sigma {float(mppi['noise_sigma']):g}, temperature {float(mppi['temperature']):g}")
    parts.append(f"cost r {float(config['radius_m']):g} m")
    parts.append(f"{config['scenes']} scenes, batch {config['batch']}")
    return "; ".join(parts)


def _cells(values: Sequence[float | None]) -> str:
    return " | ".join("-" if v is None else f.format(v) for v, f in zip(values, FORMATS, strict=True))


def _paper_table(table: PaperNavTable, evaluations: list[NavigationEvaluation]) -> list[str]:
    radius = "collision radius not given" if table.radius_m is None else f"collision radius {table.radius_m:g} m"
    lines = [f"#### {table.name} (H {table.horizon}, {radius})", "", HEADER, "|---|---|---|" + "---:|" * 5]
    for row in table.rows:
        paper = "500 UCY scenes, batch 64" + ("" if table.radius_m is not None else ", radius not given")
        values = (row.collision_pct, row.goal_error_m, row.smoothness_mps, row.jerk_mps3, row.cpu_hz)
        lines.append(f"| {row.column} (`{row.planner}`) | paper | {paper} | {_cells(values)} |")
        for e in evaluations:
            s = e.summary
            if s.planner != row.planner or int(e.config["horizon"]) != table.horizon:
                continue
            if table.radius_m is not None and abs(float(s.radius_m) - table.radius_m) > 1e-6:
                continue
            ours = (100 * s.collision_rate, s.goal_error_m, s.smoothness_mps, s.jerk_mps3, s.plans_per_s)
            lines.append(f"| | ours | {made_by(e.config)} | {_cells(ours)} |")
    return lines + [""]


def paper_comparison(evaluations: Sequence[Path | NavigationEvaluation]) -> str:
    """The paper's navigation tables at our evaluations' horizons, ours beneath each paper row (Markdown);
    empty when no evaluation has a horizon of the paper's tables."""
    read = [e if isinstance(e, NavigationEvaluation) else read_navigation_evaluation(e) for e in evaluations]
    horizons = {int(e.config["horizon"]) for e in read}
    lines = [line for table in NAV_PAPER_TABLES if table.horizon in horizons for line in _paper_table(table, read)]
    if lines:
        lines.append(
            "Paper rows: imle_gmpc.tex, 500 UCY scenes, batch 64, its sampling frequency on CPU; ours: the "
            "evaluation's collision rate at its cost radius and its plans per second."
        )
    return "\n".join(lines) + ("\n" if lines else "")
