"""`imlectl report`: evaluation artifacts -> a Markdown report with score tables and plots."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from imlectl.artifacts import atomic_directory, check_output, input_record
from imlectl.artifacts.manifest import Manifest, read_manifest, write_manifest
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.evaluation.bench_results import BENCH_KIND
from imlectl.evaluation.kinds import (
    EVALUATION_KINDS,
    LOCOMOTION_EVALUATION_KIND,
    MAZE2D_EVALUATION_KIND,
    NAVIGATION_EVALUATION_KIND,
)
from imlectl.evaluation.results import Evaluation, read_evaluation, start_cell_scores
from imlectl.models.checkpoint import CHECKPOINT_KIND
from imlectl.reports.latency_plot import LatencyRow, latency_rows, plot_latency_split
from imlectl.reports.locomotion import locomotion_table, plot_episode_outcomes
from imlectl.reports.maze2d_plot import plot_maze2d_episodes, plot_start_cell_scores
from imlectl.reports.navigation import navigation_table, plot_navigation_scenes, scene_breakdown_table
from imlectl.reports.navigation_paper import paper_comparison
from imlectl.reports.references import MAZE2D_PUBLISHED
from imlectl.reports.sweep import sweep_sections
from imlectl.reports.training import plot_training_curves, training_table
from imlectl.sweep.results import SWEEP_KIND

REPORT_KIND = "report"
REPORT_SCHEMA_VERSION = 1
register_kind(ArtifactKind(REPORT_KIND, REPORT_SCHEMA_VERSION, "`report`: `report.md` with its PNGs"))
LATENCY_PNG = "latency_split.png"
TRAINING_PNG = "training_loss.png"
LOCOMOTION_PNG = "locomotion_episodes.png"


def score_table(evaluations: list[Evaluation]) -> str:
    """The Markdown score table, one row per evaluation, with the published references beside it."""
    lines = [
        "| task | setting | planner | checkpoint step | episodes | score (± s.e.) | Diffuser (published) "
        "| IMLE (paper) | plan latency median / p95 (ms) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for ev in evaluations:
        s, c = ev.summary, ev.config
        diffuser, paper = MAZE2D_PUBLISHED.get((s.task, bool(c["multi_task"])), (float("nan"),) * 2)
        setting = "multi-task" if c["multi_task"] else "single-task"
        lines.append(
            f"| {s.task} | {setting} | {s.planner} | {c['checkpoint_step']} | {s.episodes} | "
            f"{s.score_mean:.1f} ± {s.score_se:.1f} | {diffuser} | {paper} | "
            f"{s.latency_median_ms:.2f} / {s.latency_p95_ms:.2f} |"
        )
    return "\n".join(lines)


def start_cell_table(cells: pa.Table) -> str:
    """The Markdown table of a Maze2D evaluation's score by start cell (`start_cell_scores`)."""
    lines = [
        "| start cell (row, col) | episodes | score (± s.e.) | mean return | episodes with return 0 |",
        "|---|---:|---:|---:|---:|",
    ]
    for row in cells.to_pylist():
        lines.append(
            f"| ({row['start_row']}, {row['start_col']}) | {row['episodes']} | {row['score_mean']:.1f} ± "
            f"{row['score_se']:.1f} | {row['return_mean']:.1f} | {row['zero_return']} |"
        )
    return "\n".join(lines)


def _reference(row: LatencyRow, rows: list[LatencyRow]) -> LatencyRow | None:
    """The row a ratio divides by: in the row's task, imle where present, else the fastest generative planner;
    among those, the fastest at the row's batch and dtype when there is one, else the fastest."""
    same_task = [r for r in rows if r.task == row.task]
    pool = [r for r in same_task if r.planner == "imle"] or [r for r in same_task if r.needs_checkpoint]
    matching = [r for r in pool if (r.batch, r.dtype) == (row.batch, row.dtype)]
    return min(matching or pool, key=lambda r: r.total_ms, default=None)


def latency_split_table(rows: list[LatencyRow]) -> str:
    """The Markdown table of the paper's Fig. 4: median ms per plan by stage, total, and ratio to a reference."""
    lines = [
        "| planner | task | K | generator (ms) | guidance (ms) | selection (ms) | total (ms) | ratio | reference "
        "| measured median (ms) | artifact |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|---:|---|",
    ]
    for row in rows:
        ref = _reference(row, rows)
        ratio = f"{row.total_ms / ref.total_ms:.2f}" if ref is not None and ref.total_ms > 0 else "-"
        ref_name = "-" if ref is None else ref.planner
        if ref is not None and (ref.batch, ref.dtype) != (row.batch, row.dtype):
            ref_name = " · ".join([ref.planner, f"K={ref.batch}", *([ref.dtype] if ref.dtype else [])])
        planner = row.planner + (f" ({row.dtype})" if row.dtype and row.dtype != "fp32" else "")
        measured = "-" if row.measured_ms is None else f"{row.measured_ms:.2f}"
        lines.append(
            f"| {planner} | {row.task} | {'-' if row.batch is None else row.batch} | {row.generate_ms:.2f} | "
            f"{row.guidance_ms:.2f} | {row.select_ms:.2f} | {row.total_ms:.2f} | {ratio} | {ref_name} | {measured} | "
            f"{Path(row.source).name} |"
        )
    return "\n".join(lines)


def _latency_sections(rows: list[LatencyRow], folder: Path) -> list[str]:
    """The paper's Fig. 4: the split table and a stacked bar chart of the same numbers."""
    plot_latency_split(rows, folder / LATENCY_PNG, title="Median latency per plan by stage")
    threads = sorted({int(r.threads) for r in rows if r.threads is not None})
    return [
        "## Latency split (paper Fig. 4)",
        "",
        latency_split_table(rows),
        "",
        "Each stage is the median over the artifact's timed plans, taken per stage (a benchmark's summary rows "
        "hold the same medians): generator = sampling the candidates, guidance = refinement (MPPI or cost "
        "guidance; 0 when there is none), selection = scoring and picking one. Total is the sum of the three "
        "medians; measured median is the median of the whole plan's time (wall clock around the call for UCY "
        "and benchmarks). K = candidates per plan. Ratio = total over the reference's total in the same task: "
        "imle where present, else the fastest generative planner (not straight or mppi), at the same K and dtype "
        f"when there is one. Torch threads: {', '.join(map(str, threads)) or 'unknown'}.",
        "",
        f"![latency split per plan]({LATENCY_PNG})",
        "",
    ]


def write_report(inputs: list[Path], out: Path) -> Path:
    """Read the evaluations (Maze2D, D4RL locomotion and UCY navigation), plan benchmarks, training runs and sweeps,
    then write `report.md` and PNGs, atomically. Benchmarks only feed the latency split; runs the training section;
    sweeps their results aggregated over seeds."""
    check_output(out, REPORT_KIND, inputs)
    wanted = (*EVALUATION_KINDS, BENCH_KIND, CHECKPOINT_KIND, SWEEP_KIND)
    kinds = {path: read_manifest(path, wanted).kind for path in inputs}
    runs = [path for path, kind in kinds.items() if kind == CHECKPOINT_KIND]
    sweeps = [path for path, kind in kinds.items() if kind == SWEEP_KIND]
    navigation = [path for path in inputs if kinds[path] == NAVIGATION_EVALUATION_KIND]
    locomotion = [read_evaluation(path) for path in inputs if kinds[path] == LOCOMOTION_EVALUATION_KIND]
    evaluations = [read_evaluation(path) for path in inputs if kinds[path] == MAZE2D_EVALUATION_KIND]
    timings = latency_rows([path for path in inputs if path not in runs and path not in sweeps])
    with atomic_directory(Path(out), REPORT_KIND, inputs) as tmp:
        sections = ["# imlectl report", ""]
        for path in sweeps:
            sections += sweep_sections(path)
        if evaluations:
            sections += _maze2d_sections(evaluations, tmp)
        if locomotion:
            sections += _locomotion_sections(locomotion, tmp)
        if navigation:
            sections += _navigation_sections(navigation, tmp)
        if timings:
            sections += _latency_sections(timings, tmp)
        if runs:
            plot_training_curves(runs, tmp / TRAINING_PNG)
            sections += ["## Training", "", training_table(runs), "", f"![training loss]({TRAINING_PNG})", ""]
        (tmp / "report.md").write_text("\n".join(sections))
        config = {"evaluations": [str(p) for p in inputs]}
        write_manifest(
            tmp,
            Manifest(REPORT_KIND, REPORT_SCHEMA_VERSION, "report", config, [input_record(p) for p in inputs]),
        )
    return Path(out) / "report.md"


def _navigation_sections(paths: list[Path], folder: Path) -> list[str]:
    """The UCY table in the layout of the paper's Table IV, by recording, beside the paper's tables, and a few
    scenes per evaluation."""
    sections = ["## UCY navigation", "", navigation_table(paths), ""]
    breakdown = scene_breakdown_table(paths)
    if breakdown:
        sections += ["### By recording", "", breakdown, ""]
    comparison = paper_comparison(paths)
    if comparison:
        sections += ["### Beside the paper's tables", "", comparison, ""]
    for index, path in enumerate(paths):
        for png in plot_navigation_scenes(path, folder / f"nav-{index:02d}", count=2):
            sections += [f"![{png.stem}]({png.relative_to(folder)})", ""]
    return sections


def _locomotion_sections(evaluations: list[Evaluation], folder: Path) -> list[str]:
    """The D4RL locomotion score table (paper Table I layout) and the episodes' return against length."""
    plot_episode_outcomes(evaluations, folder / LOCOMOTION_PNG)
    return [
        "## D4RL locomotion scores",
        "",
        locomotion_table(evaluations),
        "",
        "Score-ranked MPC: every env step plans from the current state and executes the first action of the "
        "highest-value candidate. Scores are D4RL normalised scores (100 = expert reference), mean ± standard error "
        "over episodes; mean length in env steps (1000 = no fall).",
        "",
        f"![episode return against length]({LOCOMOTION_PNG})",
        "",
    ]


def _maze2d_sections(evaluations: list[Evaluation], folder: Path) -> list[str]:
    """The Maze2D score table; per evaluation a PNG of planned and executed paths, and its score by start cell as a
    table and a heat map over the maze."""
    sections = ["## Maze2D scores", "", score_table(evaluations), ""]
    sections += [
        "Scores are D4RL normalised scores (100 = expert reference); s.e. is the standard error of the mean "
        "over episodes. Latency is per plan, measured in-process after warm-up with the thread count below.",
        "",
    ]
    for index, ev in enumerate(evaluations):
        s = ev.summary
        name = f"{index:02d}-{s.task}-{s.planner}.png"
        title = f"{s.task} · {s.planner} · score {s.score_mean:.1f}"
        maze = s.task.removeprefix("maze2d-")
        plot_maze2d_episodes(maze, ev.rollouts, folder / name, title)
        cells = start_cell_scores(ev.episodes)
        heat_map = name.removesuffix(".png") + "-start-cells.png"
        single_task = not ev.config["multi_task"]
        plot_start_cell_scores(maze, cells, folder / heat_map, f"{title}: mean score by start cell", single_task)
        goal = "; the goal cell outlined in the heat map" if single_task else "; a random target per episode"
        sections += [
            f"### {s.task} · {s.planner}",
            "",
            f"Evaluation `{ev.path}`, seed {ev.config['seed']}, {ev.config['num_candidates']} candidate(s) per "
            f"plan, {ev.config.get('dtype', 'fp32')}, {ev.config['threads']} thread(s).",
            "",
            f"![planned and executed paths]({name})",
            "",
            f"By the maze cell the episode starts in (row 0 at the top{goal}):",
            "",
            start_cell_table(cells),
            "",
            f"![mean score by start cell]({heat_map})",
            "",
        ]
    return sections
