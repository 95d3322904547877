"""The tiny end-to-end chain through the real CLI, the real simulator and real training."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from imlectl.artifacts import read_manifest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_smoke_pipeline(tmp_path: Path) -> None:
    env = os.environ | {"THREADS": "1", "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    result = subprocess.run(
        ["bash", str(ROOT / "pipelines" / "smoke.sh"), str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr[-3000:]
    kinds = {name: read_manifest(tmp_path / name).kind for name in ("raw", "windows", "run", "eval", "report")}
    assert kinds == {
        "raw": "trajectories",
        "windows": "windows",
        "run": "checkpoint",
        "eval": "maze2d-evaluation",
        "report": "report",
    }
    assert read_manifest(tmp_path / "run").config["step"] == 10
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| maze2d-umaze | single-task | imle | 10 | 5 |" in report
    assert "| run | imle | maze2d-umaze | fp32 · channels-first | 0 | 10 |" in report  # the training section
    assert list((tmp_path / "report").glob("*.png"))
