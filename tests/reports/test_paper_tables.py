"""The report's navigation tables beside the paper's (Table IV, Table V, appendix H 40 / H 80), on small mppi
evaluations of the shared test windows (2 scenes, H 20, 6 neighbour slots)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from nav_helpers import small_windows

from imlectl.evaluation.navigation import evaluate_navigation, read_navigation_evaluation, write_navigation_evaluation
from imlectl.planners.registry import build_planner
from imlectl.reports.markdown import write_report
from imlectl.reports.navigation_paper import made_by, paper_comparison

PAPER = "500 UCY scenes, batch 64"


@pytest.fixture(scope="module")
def evaluations(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> list[Path]:
    windows = small_windows(tmp_path_factory, project_data)
    folder = tmp_path_factory.mktemp("paper-tables")
    outs = []
    for radius in (0.5, 0.7):
        results = evaluate_navigation(build_planner("mppi", None, 8), windows, scenes=2, radius=radius, seed=0)
        write_navigation_evaluation(folder / f"mppi-r{radius}", results)
        outs.append(folder / f"mppi-r{radius}")
    return outs


def _ours(path: Path) -> str:
    e = read_navigation_evaluation(path)
    s = e.summary
    values = f"{100 * s.collision_rate:.2f} | {s.goal_error_m:.3f} | {s.smoothness_mps:.3f} | "
    values += f"{s.jerk_mps3:.3f} | {s.plans_per_s:.2f}"
    return f"| | ours | {made_by(e.config)} | {values} |"


def test_paper_rows_with_ours_beneath(evaluations: list[Path]) -> None:
    lines = paper_comparison(evaluations).splitlines()
    titles = [line for line in lines if line.startswith("####")]
    assert titles == [
        "#### Table IV (H 20, collision radius 0.5 m)",
        "#### Table IV (H 20, collision radius 0.7 m)",
        "#### Table V (H 20, collision radius 0.7 m)",
    ]  # no appendix table: no evaluation at H 40 or H 80
    mppi = [i for i, line in enumerate(lines) if line.startswith("| MPPI (`mppi`) | paper |")]
    assert lines[mppi[0]] == f"| MPPI (`mppi`) | paper | {PAPER} | 10.00 | 0.521 | 0.772 | 1.746 | 125.00 |"
    assert lines[mppi[1]] == f"| MPPI (`mppi`) | paper | {PAPER} | 16.40 | 0.570 | 0.760 | 1.781 | 125.00 |"
    assert [lines[i + 1] for i in mppi] == [_ours(evaluations[0]), _ours(evaluations[1])]  # each at its radius
    line = next(i for i, text in enumerate(lines) if text.startswith("| Line (`mppi`) | paper |"))
    assert lines[line] == f"| Line (`mppi`) | paper | {PAPER} | 16.40 | 0.570 | 0.760 | 1.746 | 125.00 |"
    assert lines[line + 1] == _ours(evaluations[1])
    assert lines[line + 2] == f"| CoBL (`cobl-mppi`) | paper | {PAPER} | 8.80 | 0.431 | 0.760 | 0.759 | 0.41 |"
    assert f"| IMLE+MPPI (`imle-mppi`) | paper | {PAPER} | - | - | - | - | 52.63 |" in lines  # "---" in the paper
    assert made_by(read_navigation_evaluation(evaluations[0]).config) == (
        "open-loop; pedestrians present, seen at t; start recorded; 6 nearest within 10 m; start clear by 1 m; "
        "cost r 0.5 m; 2 scenes, batch 8"
    )


def test_appendix_tables_take_any_radius(evaluations: list[Path]) -> None:
    e = read_navigation_evaluation(evaluations[1])
    h40 = replace(e, config=e.config | {"horizon": 40})
    lines = paper_comparison([h40]).splitlines()
    titles = [line for line in lines if line.startswith("####")]
    assert titles == ["#### appendix H 40 (H 40, collision radius not given)"]
    paper = "7.40 | 0.829 | 1.715 | 7.013 | 90.91"
    row = lines.index(f"| Straight (`mppi`) | paper | {PAPER}, radius not given | {paper} |")
    assert lines[row + 1].startswith("| | ours | open-loop;") and "cost r 0.7 m" in lines[row + 1]
    assert paper_comparison([replace(e, config=e.config | {"horizon": 100})]) == ""


def test_made_by_names_every_option() -> None:
    config = {
        "protocol": "replan", "closed_loop": False, "pedestrians": "full-track", "observe": "next", "start": "rest",
        "neighbours": "all", "neighbour_radius_m": None, "max_neighbours": None, "eval_filter": "none",
        "eval_start_clearance_m": None, "mppi_proposals": "best", "radius_m": 0.7, "scenes": 500, "batch": 64,
        "mppi": {"noise_sigma": 0.25, "temperature": 5.0, "num_samples": 32},
    }  # fmt: skip
    assert made_by(config) == (
        "replan; pedestrians full-track, seen at t + dt; start rest; all neighbours; no start filter; MPPI best; "
        "MPPI sigma 0.25, temperature 5; cost r 0.7 m; 500 scenes, batch 64"
    )
    closed = config | {"protocol": "closed-loop", "closed_loop": True, "rate_hz": 2.5}
    assert made_by(closed).startswith("closed loop 2.5 Hz; ")


def test_report_has_the_section(evaluations: list[Path], tmp_path: Path) -> None:
    text = write_report(evaluations, tmp_path / "report").read_text()
    assert text.index("## UCY navigation") < text.index("### Beside the paper's tables") < text.index("#### Table V")
