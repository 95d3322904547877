"""`imlectl report`: evaluation artifacts -> a Markdown report with a score table and maze plots."""

from __future__ import annotations

from pathlib import Path

from imlectl.artifacts import atomic_directory, input_record
from imlectl.artifacts.manifest import Manifest, read_manifest, write_manifest
from imlectl.evaluation.navigation import TASK as NAVIGATION_TASK
from imlectl.evaluation.results import Evaluation, read_evaluation
from imlectl.reports.maze2d_plot import plot_maze2d_episodes
from imlectl.reports.navigation import navigation_table, plot_navigation_scenes
from imlectl.reports.references import MAZE2D_PUBLISHED

REPORT_KIND = "report"
REPORT_SCHEMA_VERSION = 1


def score_table(evaluations: list[Evaluation]) -> str:
    """The Markdown score table, one row per evaluation, with the published references beside it."""
    lines = [
        "| task | setting | planner | checkpoint step | episodes | score (± s.e.) | Diffuser (published) "
        "| IMLE (paper) | plan latency median / p95 (ms) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for ev in evaluations:
        s, c = ev.summary, ev.config
        diffuser, paper = MAZE2D_PUBLISHED.get((s["task"], bool(c["multi_task"])), (float("nan"),) * 2)
        setting = "multi-task" if c["multi_task"] else "single-task"
        lines.append(
            f"| {s['task']} | {setting} | {s['planner']} | {c['checkpoint_step']} | {s['episodes']} | "
            f"{s['score_mean']:.1f} ± {s['score_se']:.1f} | {diffuser} | {paper} | "
            f"{s['latency_median_ms']:.2f} / {s['latency_p95_ms']:.2f} |"
        )
    return "\n".join(lines)


def write_report(inputs: list[Path], out: Path) -> Path:
    """Read the evaluations (Maze2D and UCY navigation), then write `report.md` and PNGs, atomically."""
    tasks = {path: read_manifest(path, "evaluation").config.get("task") for path in inputs}
    navigation = [path for path in inputs if tasks[path] == NAVIGATION_TASK]
    evaluations = [read_evaluation(path) for path in inputs if tasks[path] != NAVIGATION_TASK]
    with atomic_directory(Path(out)) as tmp:
        sections = ["# imlectl report", ""]
        if evaluations:
            sections += _maze2d_sections(evaluations, tmp)
        if navigation:
            sections += _navigation_sections(navigation, tmp)
        (tmp / "report.md").write_text("\n".join(sections))
        config = {"evaluations": [str(p) for p in inputs]}
        write_manifest(
            tmp,
            Manifest(REPORT_KIND, REPORT_SCHEMA_VERSION, "report", config, [input_record(p) for p in inputs]),
        )
    return Path(out) / "report.md"


def _navigation_sections(paths: list[Path], folder: Path) -> list[str]:
    """The UCY table in the layout of the paper's Table IV, and a few scenes per evaluation."""
    sections = ["## UCY navigation", "", navigation_table(paths), ""]
    for index, path in enumerate(paths):
        for png in plot_navigation_scenes(path, folder / f"nav-{index:02d}", count=2):
            sections += [f"![{png.stem}]({png.relative_to(folder)})", ""]
    return sections


def _maze2d_sections(evaluations: list[Evaluation], folder: Path) -> list[str]:
    """The Maze2D score table and one PNG of planned and executed paths per evaluation."""
    sections = ["## Maze2D scores", "", score_table(evaluations), ""]
    sections += [
        "Scores are D4RL normalised scores (100 = expert reference); s.e. is the standard error of the mean "
        "over episodes. Latency is per plan, measured in-process after warm-up with the thread count below.",
        "",
    ]
    for index, ev in enumerate(evaluations):
        name = f"{index:02d}-{ev.summary['task']}-{ev.summary['planner']}.png"
        title = f"{ev.summary['task']} · {ev.summary['planner']} · score {ev.summary['score_mean']:.1f}"
        plot_maze2d_episodes(ev.summary["task"].removeprefix("maze2d-"), ev.rollouts, folder / name, title)
        sections += [
            f"### {ev.summary['task']} · {ev.summary['planner']}",
            "",
            f"Evaluation `{ev.path}`, seed {ev.config['seed']}, {ev.config['num_candidates']} candidate(s) per "
            f"plan, {ev.config.get('dtype', 'fp32')}, {ev.config['threads']} thread(s).",
            "",
            f"![planned and executed paths]({name})",
            "",
        ]
    return sections
