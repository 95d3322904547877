"""`imlectl sweep` on a local Ray (2 CPUs): a tiny grid end to end, its rerun, its report, and a failing job.

Runs in .venv-deploy (the cluster extra); the stages run as `imlectl` subprocesses of that environment.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from imlectl.cli import main
from imlectl.sweep.results import read_results

pytest.importorskip("ray")
pytestmark = pytest.mark.cluster

ROOT = Path(__file__).resolve().parents[2]

FAILING = """
[grid]
seed = [0]
case = [
  { name = "ok", command = "data generate maze2d --maze umaze --steps 200 --seed {seed}" },
  { name = "broken", command = "train --preset no-such-preset --data {sweep}" },
]

[[stage]]
name = "only"
run = "{command} --out {out}"
"""


def _sweep(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", *args, "--cpus", "2"])
    return exit_info.value.code, capsys.readouterr().err


def _manifest_times(sweep: Path) -> dict[Path, int]:
    return {path: path.stat().st_mtime_ns for path in sweep.glob("*/**/manifest.json")}


@pytest.mark.slow
def test_tiny_grid_runs_reruns_with_nothing_recomputed_and_reports(tmp_path: Path, capsys) -> None:
    sweep = tmp_path / "sweep"
    imlectl = str(Path(sys.executable).parent / "imlectl")
    code, err = _sweep(capsys, str(ROOT / "sweeps" / "tiny.toml"), "--out", str(sweep), "--imlectl", imlectl)
    assert code in (0, None), err
    results = read_results(sweep).table.to_pylist()
    assert [(r["seed"], r["preset"], r["status"], r["reused"]) for r in results] == [
        (0, "maze2d-umaze", "done", False),
        (0, "cfm-maze2d-umaze", "done", False),
        (1, "maze2d-umaze", "done", False),
        (1, "cfm-maze2d-umaze", "done", False),
    ]
    assert all(r["episodes"] == 2 and r["planner"] in ("imle", "cfm") for r in results)
    written = _manifest_times(sweep)
    assert len(written) == 2 + 2 * 4  # setup raw and windows, then train and eval per job

    code, err = _sweep(capsys, str(ROOT / "sweeps" / "tiny.toml"), "--out", str(sweep))
    assert code in (0, None), err
    assert _manifest_times(sweep) == written
    assert all(r["reused"] for r in read_results(sweep).table.to_pylist())

    with pytest.raises(SystemExit) as exit_info:
        main(["report", "--in", str(sweep), "--out", str(tmp_path / "report")])
    assert exit_info.value.code == 0
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| preset | seeds done | failed | score_mean | latency_median_ms |" in report
    for preset in ("maze2d-umaze", "cfm-maze2d-umaze"):
        row = next(line for line in report.splitlines() if line.startswith(f"| {preset} | 2 | 0 | "))
        assert row.count(" ± ") == 2, row


def test_a_failing_job_is_retried_once_then_reported(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "failing.toml"
    spec.write_text(FAILING)
    sweep = tmp_path / "sweep"
    code, err = _sweep(capsys, str(spec), "--out", str(sweep))
    assert code == 1
    assert "error: seed=0,case=broken failed after 2 attempt(s): only: exited with 2" in " ".join(err.split())
    rows = {row["job"]: row for row in read_results(sweep).table.to_pylist()}
    assert rows["seed=0,case=ok"]["status"] == "done" and rows["seed=0,case=ok"]["attempts"] == 1
    broken = rows["seed=0,case=broken"]
    assert broken["status"] == "failed" and broken["attempts"] == 2 and "no-such-preset" in broken["error"]
    assert Path(broken["log"]).is_file()
