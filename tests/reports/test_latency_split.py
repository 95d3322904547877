"""The report's latency split (paper Fig. 4): rows from evaluation and benchmark artifacts, table and PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from nav_helpers import small_windows

from imlectl.artifacts import Manifest, atomic_directory, read_manifest, read_table, write_manifest, write_table
from imlectl.errors import ArtifactError
from imlectl.evaluation.bench_results import write_bench
from imlectl.evaluation.maze2d import evaluate_maze2d
from imlectl.evaluation.navigation import evaluate_navigation, write_navigation_evaluation
from imlectl.evaluation.results import write_maze2d_evaluation
from imlectl.planners.base import Plan, PlanContext, PlanTimings
from imlectl.planners.registry import build_planner
from imlectl.reports.latency_plot import LatencyRow, evaluation_latency_row, latency_rows, plot_latency_split
from imlectl.reports.markdown import LATENCY_PNG, write_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# Per-episode (generate, refine, select) ms of the fake Maze2D planner. The per-stage medians (3, 2, 1) are
# not the stages of any one plan, and their sum (6) is not the median total (totals 8, 7.5, 8, 104.5, 22:
# median 8), so a table built from the median plan or from the totals would not match.
TIMINGS = [(1.0, 6.0, 1.0), (5.0, 2.0, 0.5), (3.0, 4.5, 0.5), (100.0, 0.5, 4.0), (2.0, 1.0, 19.0)]


class TimedStayPlanner:
    """Holds the start position, and reports the TIMINGS of its episode (scaled) as its stage timings."""

    num_candidates = 1

    def __init__(self, name: str, scale: float) -> None:
        self.name, self.scale, self.episode = name, scale, -1

    def plan(self, ctx: PlanContext, *, generator=None) -> Plan:
        obs = ctx.observation[:, :2]
        traj = np.repeat(np.concatenate([obs, np.zeros((1, 4))], 1)[:, None], 8, 1).astype(np.float32)
        g, r, s = TIMINGS[max(self.episode, 0)]
        return Plan(traj, traj[:, None], np.zeros((1, 1)), PlanTimings(g * self.scale, r * self.scale, s * self.scale))

    def reset(self) -> None:
        self.episode += 1


def _maze2d_eval(out: Path, planner: str, scale: float) -> Path:
    results = evaluate_maze2d(TimedStayPlanner(planner, scale), "umaze", episodes=len(TIMINGS), seed=0)
    config = {
        "task": "maze2d-umaze",
        "planner": planner,
        "checkpoint": "none",
        "checkpoint_step": 0,
        "episodes": len(TIMINGS),
        "seed": 0,
        "multi_task": False,
        "num_candidates": 1,
        "dtype": "fp32",
        "threads": 1,
    }
    write_maze2d_evaluation(out, results, config, [])
    return out


def _hand_medians(path: Path) -> list[float]:
    """Per-stage medians of latency.parquet, by hand: sort each column and take the middle (odd counts)."""
    table = read_table(path / "latency.parquet").to_pydict()
    out = []
    for column in ("generate_ms", "refine_ms", "select_ms"):
        values = sorted(table[column])
        n = len(values)
        out.append(values[n // 2] if n % 2 else (values[n // 2 - 1] + values[n // 2]) / 2)
    return out


def _latency_table(report: str) -> dict[str, list[str]]:
    """The latency split table's rows, keyed by their artifact folder name."""
    section = report.split("## Latency split (paper Fig. 4)", 1)[1]
    lines = [line for line in section.splitlines() if line.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header == [
        "planner",
        "task",
        "K",
        "generator (ms)",
        "guidance (ms)",
        "selection (ms)",
        "total (ms)",
        "ratio",
        "reference",
        "measured median (ms)",
        "artifact",
    ]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[1:]]
    return {row[-1]: row for row in rows}


@pytest.fixture(scope="module")
def nav_eval(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> Path:
    windows = small_windows(tmp_path_factory, project_data)
    results = evaluate_navigation(build_planner("mppi", None, num_candidates=8), windows, scenes=3, radius=0.5, seed=0)
    out = tmp_path_factory.mktemp("latency") / "nav-mppi"
    write_navigation_evaluation(out, results)
    return out


def test_report_section_table_and_png(nav_eval: Path, tmp_path: Path) -> None:
    imle = _maze2d_eval(tmp_path / "maze-imle", "imle", 1.0)
    diffuser = _maze2d_eval(tmp_path / "maze-diffuser", "diffuser", 100.0)
    report = write_report([imle, diffuser, nav_eval], tmp_path / "report")
    text = report.read_text()
    # the existing sections are still there, before the new one
    assert text.index("## Maze2D scores") < text.index("## UCY navigation") < text.index("## Latency split")
    assert f"![latency split per plan]({LATENCY_PNG})" in text
    table = _latency_table(text)
    assert list(table) == ["maze-imle", "maze-diffuser", "nav-mppi"]

    # Maze2D: the fake planner's per-stage medians, computed by hand from latency.parquet and known exactly
    assert _hand_medians(imle) == pytest.approx([3.0, 2.0, 1.0])
    assert _hand_medians(diffuser) == pytest.approx([300.0, 200.0, 100.0])
    assert table["maze-imle"] == [
        "imle", "maze2d-umaze", "1", "3.00", "2.00", "1.00", "6.00", "1.00", "imle", "8.00", "maze-imle",
    ]  # fmt: skip
    assert table["maze-diffuser"] == [
        "diffuser", "maze2d-umaze", "1", "300.00", "200.00", "100.00", "600.00", "100.00", "imle", "800.00",
        "maze-diffuser",
    ]  # fmt: skip

    # UCY: real timings of 3 MPPI plans; no generative planner in the task, so no ratio
    g, r, s = _hand_medians(nav_eval)
    wall = read_table(nav_eval / "latency.parquet").column("wall_ms").to_pylist()
    row = table["nav-mppi"]
    assert row[:3] == ["mppi", "ucy", "8"]
    assert [float(c) for c in row[3:7]] == pytest.approx([g, r, s, g + r + s], abs=0.0051)
    assert row[7:9] == ["-", "-"]
    assert float(row[9]) == pytest.approx(sorted(wall)[1], abs=0.0051)
    assert r > 0  # MPPI's refinement is timed as guidance

    png = tmp_path / "report" / LATENCY_PNG
    assert png.read_bytes()[:8] == PNG_MAGIC
    image = imread(png)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 600
    assert image[..., :3].std() > 0.05  # not a blank canvas
    manifest = read_manifest(tmp_path / "report", "report")
    assert LATENCY_PNG in manifest.files and manifest.config["evaluations"] == [str(imle), str(diffuser), str(nav_eval)]


def test_benchmarks_feed_the_split_with_ratios_at_the_same_batch(tmp_path: Path) -> None:
    def case(planner: str, batch: int, generate: float, refine: float, select: float) -> dict:
        total = generate + refine + select
        return {
            "planner": planner,
            "batch": batch,
            "dtype": "fp32",
            "median_ms": total + 0.25,
            "p95_ms": total + 1,
            "generate_ms": generate,
            "refine_ms": refine,
            "select_ms": select,
            "plans_per_s": 1e3 / total,
        }

    summary = [
        case("imle", 8, 4.0, 0.0, 1.0),
        case("imle", 64, 9.0, 0.0, 1.0),
        case("imle-mppi", 64, 9.0, 4.0, 2.0),
        case("mppi", 64, 0.5, 1.0, 0.5),
    ]
    config = {"mode": "plan", "task": "nav", "repeats": 3, "warmup": 1, "weights": "random weights"}
    write_bench(tmp_path / "bench", config, summary)
    report = write_report([tmp_path / "bench"], tmp_path / "report").read_text()
    assert "## Maze2D scores" not in report and "## UCY navigation" not in report
    lines = [line for line in report.split("## Latency split (paper Fig. 4)")[1].splitlines() if line.startswith("| ")]
    assert lines[1:] == [
        "| imle | nav | 8 | 4.00 | 0.00 | 1.00 | 5.00 | 1.00 | imle | 5.25 | bench |",
        "| imle | nav | 64 | 9.00 | 0.00 | 1.00 | 10.00 | 1.00 | imle | 10.25 | bench |",
        "| imle-mppi | nav | 64 | 9.00 | 4.00 | 2.00 | 15.00 | 1.50 | imle | 15.25 | bench |",
        "| mppi | nav | 64 | 0.50 | 1.00 | 0.50 | 2.00 | 0.20 | imle | 2.25 | bench |",
    ]
    assert (tmp_path / "report" / LATENCY_PNG).read_bytes()[:8] == PNG_MAGIC

    write_bench(tmp_path / "train", {"mode": "train", "preset": "maze2d-umaze"}, [{"precision": "fp32", "steps": 2}])
    with pytest.raises(ArtifactError, match="'train' benchmark has no plan latency"):
        write_report([tmp_path / "train"], tmp_path / "bad")
    assert not (tmp_path / "bad").exists()


def _bare_evaluation(out: Path, summary: dict, latency: dict) -> Path:
    """A UCY evaluation under the legacy kind `evaluation`, read as a `navigation-evaluation`."""
    with atomic_directory(out, "evaluation") as tmp:
        write_table(tmp / "summary.parquet", {k: [v] for k, v in summary.items()})
        write_table(tmp / "latency.parquet", latency)
        write_manifest(tmp, Manifest("evaluation", 1, "eval", {"task": "ucy", "planner": "imle", "batch": 4}))
    return out


def test_summary_fallback_and_no_timings(tmp_path: Path) -> None:
    split = {"generate_ms": 7.0, "refine_ms": 0.0, "select_ms": 0.5}
    fallback = _bare_evaluation(
        tmp_path / "a", {"planner": "imle", "latency_median_ms": 99.0, **split}, {"wall_ms": [8.0, 9.0, 10.0]}
    )
    row = evaluation_latency_row(fallback)
    assert row == LatencyRow(
        "imle · ucy · K=4", 7.0, 0.0, 0.5, "imle", "ucy", 4, None, 9.0, None, str(fallback), needs_checkpoint=True
    )  # the measured median comes from the per-plan wall times; no checkpoint recorded: imle is not straight or mppi
    none = _bare_evaluation(tmp_path / "b", {"planner": "imle"}, {"wall_ms": [8.0]})
    assert evaluation_latency_row(none) is None
    # two rows with the same label get their folder names
    assert [r.label for r in latency_rows([fallback, none, fallback])] == ["imle · ucy · K=4 (a)"] * 2


def test_plot_scales_and_rejects_no_rows(tmp_path: Path) -> None:
    rows = [LatencyRow("fast", 1.0, 0.5, 0.1), LatencyRow("slow", 150.0, 0.0, 0.2)]
    for log_x, name in ((None, "auto.png"), (False, "linear.png"), (True, "log.png")):
        out = plot_latency_split(rows, tmp_path / name, log_x=log_x)
        assert out.read_bytes()[:8] == PNG_MAGIC and imread(out).shape[1] > 600
    # auto picks the log axis for a 150x spread, so it draws the same picture as log_x=True
    assert np.array_equal(imread(tmp_path / "auto.png"), imread(tmp_path / "log.png"))
    assert not np.array_equal(imread(tmp_path / "auto.png"), imread(tmp_path / "linear.png"))
    with pytest.raises(ValueError, match="at least one row"):
        plot_latency_split([], tmp_path / "none.png")


def test_the_reference_is_a_planner_its_artifact_records_as_needing_a_checkpoint(tmp_path: Path) -> None:
    def case(planner: str, total: float, needs_checkpoint: bool) -> dict:
        split = {"generate_ms": total / 2, "refine_ms": total / 4, "select_ms": total / 4}
        return {"planner": planner, "batch": 8, "dtype": "fp32", "median_ms": total, **split} | {
            "needs_checkpoint": needs_checkpoint
        }

    # no imle row: the fastest row recorded as needing a checkpoint is the reference; "swarm" is fastest but
    # its benchmark says it runs without one (a name the report cannot know)
    summary = [case("cobl", 8.0, True), case("cfm-nav", 4.0, True), case("swarm", 1.0, False)]
    write_bench(tmp_path / "bench", {"mode": "plan", "task": "nav", "weights": "random weights"}, summary)
    rows = latency_rows([tmp_path / "bench"])
    # a planner recorded under its older name (cfm-nav) reads as the one name (cfm)
    assert [(r.planner, r.needs_checkpoint) for r in rows] == [("cobl", True), ("cfm", True), ("swarm", False)]
    report = write_report([tmp_path / "bench"], tmp_path / "report").read_text()
    table = {line.split(" | ")[0][2:]: line.split(" | ") for line in report.splitlines() if "| nav | 8 |" in line}
    assert {planner: cells[8] for planner, cells in table.items()} == {"cfm": "cfm", "cobl": "cfm", "swarm": "cfm"}
    assert table["cobl"][7] == "2.00" and table["swarm"][7] == "0.25"


def test_an_evaluation_records_its_checkpoint_and_an_older_one_falls_back_to_the_planner(
    nav_eval: Path, tmp_path: Path
) -> None:
    imle = _maze2d_eval(tmp_path / "maze-imle", "imle", 1.0)  # its config names a checkpoint
    assert evaluation_latency_row(imle).needs_checkpoint
    manifest = read_manifest(nav_eval, "navigation-evaluation")
    assert "checkpoint" not in manifest.config  # written by the library, without `eval`'s config
    assert not evaluation_latency_row(nav_eval).needs_checkpoint  # mppi: the fallback by name
    # `eval --task ucy` records the checkpoint, None for a planner without one: the record wins over the name
    split = {"generate_ms": 1.0, "refine_ms": 0.0, "select_ms": 0.5}
    for checkpoint, needs in ((None, False), ("run", True)):
        out = _bare_evaluation(tmp_path / str(checkpoint), {"planner": "imle", **split}, {"wall_ms": [2.0]})
        config = read_manifest(out).config | {"checkpoint": checkpoint}
        with atomic_directory(tmp_path / f"{checkpoint}-recorded", "evaluation") as tmp:
            for name in ("summary.parquet", "latency.parquet"):
                (tmp / name).write_bytes((out / name).read_bytes())
            write_manifest(tmp, Manifest("evaluation", 1, "eval", config))
        assert evaluation_latency_row(tmp_path / f"{checkpoint}-recorded").needs_checkpoint is needs
