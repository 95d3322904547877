"""Running a unit's stages as `imlectl` subprocesses, and telling a finished stage from one to run.

A stage is done when its --out holds a valid artifact of the kind it wrote and its record `STAGE.stage.json`
(written beside the --out after the command exited 0) holds the same arguments: a changed command, a killed
run (a training run's checkpoints are valid artifacts long before it ends) or a damaged artifact runs again.
The command's output goes to `STAGE.log` beside its --out. On Linux a stage gets SIGTERM when the process
that runs it dies (a stopped sweep, a killed Ray worker): training saves a checkpoint and exits, and no stage
outlives the sweep holding its writer lock.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from imlectl.artifacts import atomic_file, read_manifest
from imlectl.errors import ArtifactError
from imlectl.sweep.plan import StageRun, Unit


@dataclass(frozen=True)
class UnitResult:
    """How a unit's run ended: which stages ran, and the error of the one that failed."""

    id: str
    ok: bool
    ran: tuple[str, ...]
    error: str | None = None
    log: str | None = None
    seconds: float = 0.0


def default_executable() -> str:
    """The `imlectl` of the environment this process runs in."""
    return str(Path(sys.executable).parent / "imlectl")


def record_path(stage: StageRun) -> Path:
    return stage.out.with_name(f"{stage.out.name}.stage.json")


def log_path(stage: StageRun) -> Path:
    return stage.out.with_name(f"{stage.out.name}.log")


def stage_done(stage: StageRun) -> bool:
    """Whether the stage's artifact is there, valid, of its kind and written by the same arguments."""
    try:
        record = json.loads(record_path(stage).read_text())
        if record["args"] != list(stage.args):
            return False
        read_manifest(stage.out, record["kind"])
    except (OSError, ValueError, KeyError, TypeError, ArtifactError):
        return False
    return True


def unit_done(unit: Unit) -> bool:
    return all(stage_done(stage) for stage in unit.stages)


def run_unit(unit: Unit, executable: str | None, cwd: str) -> UnitResult:
    """Run the stages of `unit` not done yet, in order, each `EXECUTABLE ARGS`; stop at the first that fails."""
    start, ran = time.monotonic(), []
    command = executable or default_executable()
    for stage in unit.stages:
        if stage_done(stage):
            continue
        log = log_path(stage)
        log.parent.mkdir(parents=True, exist_ok=True)
        ran.append(stage.name)
        error = _run_stage(stage, command, cwd, log)
        if error is not None:
            return UnitResult(unit.id, False, tuple(ran), f"{stage.name}: {error}", str(log), time.monotonic() - start)
    return UnitResult(unit.id, True, tuple(ran), seconds=time.monotonic() - start)


def _run_stage(stage: StageRun, command: str, cwd: str, log: Path) -> str | None:
    """Run one stage; None when it wrote its artifact, else the error in one line."""
    with open(log, "w") as handle:
        try:
            code = subprocess.run(
                [command, *stage.args],
                stdout=handle,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=cwd if os.path.isdir(cwd) else None,
                env=os.environ | {"COLUMNS": "120"},
                preexec_fn=_terminate_with_parent if sys.platform == "linux" else None,
                check=False,
            ).returncode
        except OSError as exc:
            return f"cannot run {command} ({exc.strerror}); name the imlectl to run with --imlectl"
    if code != 0:
        return f"exited with {code}: {_last_line(log)}"
    try:
        manifest = read_manifest(stage.out)
    except ArtifactError as exc:
        return f"exited 0 without an artifact at its --out ({exc})"
    with atomic_file(record_path(stage), ".json") as tmp:
        tmp.write_text(json.dumps({"args": list(stage.args), "kind": manifest.kind}, indent=2) + "\n")
    return None


def _terminate_with_parent() -> None:
    """In the child before exec: ask Linux for SIGTERM when the parent dies (prctl PR_SET_PDEATHSIG)."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)


def _last_line(log: Path) -> str:
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    return lines[-1] if lines else "no output"
