"""The benchmark pipelines (locomotion.sh, ucy-benchmark.sh, serve-bench.sh in pipelines/) end to end on tiny sizes.

The same scripts a user runs for the paper's tables, through the real CLI, data, simulators and training; only
their size knobs (environment variables) are turned down, so a renamed option or a broken stage fails CI.
"""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from nav_helpers import small_windows, tiny_nav_run

from imlectl.artifacts import read_manifest

ROOT = Path(__file__).resolve().parents[1]
TINY_SET = (
    "model.base_dim=8 model.cond_dim=16 model.dim_mults=[1,2] model.groups=4 imle.select_size=16 imle.inner_steps=5"
    " train.batch_size=8 train.log_every=5 train.checkpoint_every=10 train.warmup_steps=5"
    " diffusion.num_train_steps=20 diffusion.sample_steps=5"
)


def _run(script: str, *args: Path, **knobs: str) -> str:
    venv_bin = Path(sys.executable).parent
    path = f"{venv_bin}{os.pathsep}{os.environ['PATH']}"
    env = os.environ | knobs | {"PATH": path, "VIRTUAL_ENV": str(venv_bin.parent)}
    command = ["bash", str(ROOT / "pipelines" / script), *map(str, args)]
    result = subprocess.run(command, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


@pytest.mark.slow
def test_locomotion_pipeline(project_data: Path, tmp_path: Path) -> None:
    knobs = {"ENV": "hopper", "POLICY": "expert", "DATA_STEPS": "2000", "STEPS": "10", "EPISODES": "1"}
    knobs |= {"DIFFUSER_EPISODES": "1", "MAX_STEPS": "3", "THREADS": "1", "IMLECTL_DATA": str(project_data)}
    knobs |= {"GRAPH": "eager"}  # three plans: compiling the network would take longer
    knobs |= {"SET": f"{TINY_SET} value.base_dim=8 value.dim_mults=[1,2]"}
    _run("locomotion.sh", tmp_path, **knobs)
    name = tmp_path / "hopper-expert"
    for run, family in (("imle", "imle"), ("value", "value"), ("diffuser", "diffusion")):
        config = read_manifest(Path(f"{name}-{run}"), "checkpoint").config
        assert config["step"] == 10 and config["family"] == family
    for planner in ("imle", "diffuser"):
        summary = read_manifest(Path(f"{name}-eval-{planner}"), "locomotion-evaluation").config["summary"]
        assert summary["planner"] == planner and summary["episodes"] == 1 and 1 <= summary["plans"] <= 3
    report = Path(f"{name}-report") / "report.md"
    assert "## D4RL locomotion scores" in report.read_text()


@pytest.mark.slow
def test_ucy_benchmark_pipeline(project_data: Path, tmp_path: Path) -> None:
    knobs = {"TRAIN": "eth", "TEST": "zara1", "AUGMENT": "1", "SCENES": "1", "RADII": "0.5", "FAST": "0"}
    knobs |= {"STEPS": "10", "THREADS": "1", "IMLECTL_DATA": str(project_data)}
    knobs |= {"SET": f"{TINY_SET} train.compile=false train.layout=channels-first train.precision=fp32"}
    _run("ucy-benchmark.sh", tmp_path, **knobs)
    open_loop = ("straight", "mppi", "imle", "imle-mppi", "cobl", "cobl-mppi", "cfm", "cfm-mppi")
    for planner in open_loop:
        summary = read_manifest(tmp_path / f"eval-{planner}-r0.5", "navigation-evaluation").config["summary"]
        assert summary["scenes"] == 1 and 0 <= summary["collision_rate_0p5m"] <= 1
    for planner in open_loop[:4]:
        closed = read_manifest(tmp_path / f"eval-{planner}-r0.5-closed", "navigation-evaluation")
        assert closed.config["summary"]["closed_loop"]
    report = (tmp_path / "report" / "report.md").read_text()
    assert "## UCY navigation" in report and all(f"| {planner} |" in report for planner in open_loop)


@pytest.mark.slow
def test_serve_bench_pipeline(tmp_path_factory: pytest.TempPathFactory, project_data: Path, tmp_path: Path) -> None:
    run, windows = tiny_nav_run(tmp_path_factory, project_data), small_windows(tmp_path_factory, project_data)
    with socket.socket() as probe:  # a free port for the server
        probe.bind(("127.0.0.1", 0))
        port = str(probe.getsockname()[1])
    knobs = {"REQUESTS": "40", "RATE": "20", "CANDIDATES": "4", "FAST": "0", "THREADS": "1", "PORT": port}
    _run("serve-bench.sh", run, windows, tmp_path, **knobs)
    replay = json.loads((tmp_path / "replay.json").read_text())
    assert (replay["requests"], replay["scenes"], replay["errors"], replay["candidates"]) == (40, 1, 0, 4)
    summary = read_manifest(tmp_path / "closed-loop", "navigation-evaluation").config["summary"]
    assert summary["scenes"] == 1 and summary["closed_loop"] and summary["batch"] == 4


DEPLOY_VENV = ROOT / ".venv-deploy"  # the deploy extra's environment, beside .venv (pipelines/test.sh)


@pytest.mark.slow
@pytest.mark.skipif(not (DEPLOY_VENV / "bin" / "imlectl").exists(), reason="needs .venv-deploy (pipelines/test.sh)")
def test_serve_bench_pipeline_with_an_exported_plan(
    tmp_path_factory: pytest.TempPathFactory, project_data: Path, tmp_path: Path
) -> None:
    run, windows = tiny_nav_run(tmp_path_factory, project_data), small_windows(tmp_path_factory, project_data)
    plan = tmp_path / "plan.onnx"
    export = [str(DEPLOY_VENV / "bin" / "imlectl"), "export", "onnx", "--checkpoint", str(run), "--out", str(plan)]
    exported = subprocess.run([*export, "--planner", "imle-mppi", "--candidates", "4"], capture_output=True, text=True)
    assert exported.returncode == 0, exported.stderr[-3000:]
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = str(probe.getsockname()[1])
    knobs = {"REQUESTS": "40", "RATE": "20", "THREADS": "1", "PORT": port, "DEPLOY_VENV": str(DEPLOY_VENV)}
    _run("serve-bench.sh", plan, windows, tmp_path / "bench", **knobs)
    replay = json.loads((tmp_path / "bench" / "replay.json").read_text())
    assert (replay["requests"], replay["errors"], replay["planner"], replay["candidates"]) == (40, 0, "imle-onnx", 4)
    closed = read_manifest(tmp_path / "bench" / "closed-loop", "navigation-evaluation").config
    assert closed["planner"] == "imle-onnx" and closed["summary"]["closed_loop"] and closed["summary"]["batch"] == 4
