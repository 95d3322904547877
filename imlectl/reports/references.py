"""Published numbers: Maze2D normalised scores (paper Table III; Diffuser's from janner2022diffuser) and the
paper's UCY navigation tables (Table IV, Table V, the appendix H 40 and H 80 tables of imle_gmpc.tex)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

# (task, multi_task) -> (Diffuser, paper's IMLE)
MAZE2D_PUBLISHED: Final[dict[tuple[str, bool], tuple[float, float]]] = {
    ("maze2d-umaze", False): (113.9, 124.8),
    ("maze2d-medium", False): (121.5, 117.3),
    ("maze2d-large", False): (123.0, 129.2),
    ("maze2d-umaze", True): (128.9, 132.3),
    ("maze2d-medium", True): (127.2, 127.8),
    ("maze2d-large", True): (132.1, 137.1),
}


@dataclass(frozen=True)
class PaperNavRow:
    """One planner column of a paper navigation table, and the planner of ours we read it as."""

    column: str  # the paper's name
    planner: str  # ours
    collision_pct: float | None  # None: not reported ("---")
    goal_error_m: float | None
    smoothness_mps: float | None
    jerk_mps3: float | None
    cpu_hz: float  # sampling frequency on CPU (plans per second)


@dataclass(frozen=True)
class PaperNavTable:
    """A navigation table of the paper (imle_gmpc.tex), 500 UCY scenes, batch 64."""

    name: str
    horizon: int  # H steps over the same 8 s
    radius_m: float | None  # the collision radius; None where the paper gives none (appendix tables)
    rows: tuple[PaperNavRow, ...]


_R = PaperNavRow
# Table V and the appendix compare MPPI warm starts: "Line" / "Straight" is MPPI from the straight line (our
# `mppi`, whose cold start is the line), the generators' columns MPPI from their samples (our `*-mppi`).
NAV_PAPER_TABLES: Final[tuple[PaperNavTable, ...]] = (
    PaperNavTable("Table IV", 20, 0.5, (
        _R("MPPI", "mppi", 10.00, 0.521, 0.772, 1.746, 125.00),
        _R("CoBL", "cobl", 10.20, 0.050, 0.606, 1.407, 0.41),
        _R("CFM", "cfm", 5.80, 0.431, 0.623, 0.812, 2.65),
        _R("IMLE", "imle", 9.80, 0.181, 0.397, 0.458, 76.92),
        _R("IMLE+MPPI", "imle-mppi", 4.60, 0.360, 0.394, 0.479, 52.63),
    )),
    PaperNavTable("Table IV", 20, 0.7, (
        _R("MPPI", "mppi", 16.40, 0.570, 0.760, 1.781, 125.00),
        _R("CoBL", "cobl", 22.20, 0.048, 0.605, 1.396, 0.41),
        _R("CFM", "cfm", 28.40, 0.073, 0.612, 0.740, 2.65),
        _R("IMLE", "imle", 20.60, 0.186, 0.394, 0.461, 76.92),
        _R("IMLE+MPPI", "imle-mppi", None, None, None, None, 52.63),
    )),
    PaperNavTable("Table V", 20, 0.7, (
        _R("Line", "mppi", 16.40, 0.570, 0.760, 1.746, 125.00),
        _R("CoBL", "cobl-mppi", 8.80, 0.431, 0.760, 0.759, 0.41),
        _R("CFM", "cfm-mppi", 11.40, 0.447, 0.613, 0.787, 2.55),
        _R("IMLE", "imle-mppi", 10.20, 0.396, 0.394, 0.484, 52.63),
    )),
    PaperNavTable("appendix H 40", 40, None, (
        _R("Straight", "mppi", 7.40, 0.829, 1.715, 7.013, 90.91),
        _R("CoBL", "cobl-mppi", 6.40, 0.913, 0.891, 0.883, 0.19),
        _R("CFM", "cfm-mppi", 8.40, 0.842, 0.493, 1.141, 1.50),
        _R("IMLE", "imle-mppi", 5.60, 0.561, 0.817, 1.549, 34.48),
    )),
    PaperNavTable("appendix H 80", 80, None, (
        _R("Straight", "mppi", 1.40, 0.518, 3.736, 27.997, 50.00),
        _R("CoBL", "cobl-mppi", 0.60, 0.672, 1.571, 3.152, 0.10),
        _R("CFM", "cfm-mppi", 1.20, 0.580, 0.465, 2.405, 0.70),
        _R("IMLE", "imle-mppi", 1.40, 0.352, 1.016, 3.505, 21.74),
    )),
)  # fmt: skip
