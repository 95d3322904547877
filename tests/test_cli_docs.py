"""docs/cli.md is generated from the Typer app; it must match the code."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_cli_reference_is_up_to_date(tmp_path: Path) -> None:
    out = tmp_path / "cli.md"
    env = os.environ | {"PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", "COLUMNS": "100"}
    subprocess.run(["bash", str(ROOT / "pipelines" / "cli-docs.sh"), str(out)], check=True, env=env, cwd=ROOT)
    assert out.read_text() == (ROOT / "docs" / "cli.md").read_text(), "run: bash pipelines/cli-docs.sh"
