"""A navigation run's plan exported whole to ONNX: parity with the torch planners, the torch-free server, errors.

Needs the deploy extra (onnx, onnxscript, onnxruntime), as tests/deploy/test_onnx.py: run with
`.venv-deploy/bin/python -m pytest -q -m deploy tests/deploy`; elsewhere these tests are skipped.
The generator has random weights (tests/nav_helpers.py): parity does not depend on training.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import replace
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest
import torch
from cli_helpers import one_error_line
from nav_helpers import random_nav_run

from imlectl.planners.base import Plan
from imlectl.planners.nav_base import NavPlanContext

_DEPLOY_EXTRA = all(find_spec(name) is not None for name in ("onnx", "onnxscript", "onnxruntime"))
pytestmark = [
    pytest.mark.deploy,
    pytest.mark.skipif(not _DEPLOY_EXTRA, reason="needs the deploy extra: run in .venv-deploy (docs/deploy.md)"),
]

K = 6  # candidates exported
PARITY_ATOL = 1e-4  # max abs error of plan rows, float32 (docs/deploy.md)
PEDESTRIAN = [[2.0, 0.2, -1.0, 0.0]]


@pytest.fixture(scope="module")
def nav_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return random_nav_run(tmp_path_factory.mktemp("nav") / "run")


@pytest.fixture(scope="module")
def exported(nav_run: Path) -> dict[str, Path]:
    """Both plans, exported by the CLI."""
    from typer.testing import CliRunner

    from imlectl.cli import app

    files = {}
    for planner in ("imle", "imle-mppi"):
        out = nav_run.parent / f"{planner}.onnx"
        args = ["export", "onnx", "--checkpoint", str(nav_run), "--out", str(out), "--candidates", str(K)]
        result = CliRunner().invoke(app, [*args, "--planner", planner])
        assert result.exit_code == 0, result.output
        files[planner] = out
    return files


def _context(batch: int, **overrides: object) -> NavPlanContext:
    """Robots walking +x towards goals ahead, one pedestrian in the way and an empty slot in the first problem."""
    values = dict(
        observation=np.array([[0.0, 0.0, 1.0, 0.0], [0.5, 0.2, 0.3, 0.1]], np.float32)[:batch],
        goal=np.array([[8.0, 0.0], [3.0, 3.0]], np.float32)[:batch],
        neighbours=np.array(
            [[[4.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], [[2.0, 0.5, -1.0, 0.0], [1.0, 1.0, 0.0, 0.0]]], np.float32
        )[:batch],
        neighbour_mask=np.array([[True, False], [True, True]])[:batch],
        ego_history=np.tile(np.array([0.0, 0.0, 1.0, 0.0], np.float32), (batch, 5, 1)),
        radius_m=0.5,
        horizon=20,
        dt_s=0.4,
    )
    return NavPlanContext(**(values | overrides))


def _torch_draws(planner, batch: int, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The latents and MPPI draws a torch planner makes from `seed`, in its order, in the graph's layout."""
    info = planner.info
    generator = torch.Generator().manual_seed(seed)
    latents = torch.randn((batch * K, info.latent_dim, info.layout.horizon), generator=generator)
    latents = latents.view(batch, K, info.latent_dim, -1).numpy()
    if not info.noise_shape:
        return latents, None
    iterations, *per_iteration = info.noise_shape
    draws = [torch.randn((batch, *per_iteration), generator=generator) for _ in range(iterations)]
    return latents, torch.stack(draws, 1).numpy()


def _assert_same_plan(got: Plan, expected: Plan) -> None:
    assert got.trajectory.shape == expected.trajectory.shape and got.candidates.shape == expected.candidates.shape
    assert np.array_equal(got.costs.argmin(1), expected.costs.argmin(1))
    assert np.abs(got.trajectory - expected.trajectory).max() < PARITY_ATOL
    assert np.abs(got.candidates - expected.candidates).max() < PARITY_ATOL
    np.testing.assert_allclose(got.costs, expected.costs, rtol=1e-4, atol=1e-3)


CASES = {
    "cold": {},
    "steps-left": {"steps_left": 7},
    "no-pedestrians": {"neighbours": np.zeros((2, 0, 4), np.float32), "neighbour_mask": np.zeros((2, 0), bool)},
    "all-present": {"neighbour_mask": np.ones((2, 2), bool)},
}


@pytest.mark.parametrize("planner", ["imle", "imle-mppi"])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("batch", [1, 2])
def test_the_graph_plans_as_the_torch_planner(
    nav_run: Path, exported: dict[str, Path], planner: str, case: str, batch: int
) -> None:
    from imlectl.planners.onnx_nav import OnnxNavPlanner
    from imlectl.planners.registry import build_planner

    reference = build_planner(planner, nav_run, K)
    onnx = OnnxNavPlanner(exported[planner])
    overrides = {key: value[:batch] if isinstance(value, np.ndarray) else value for key, value in CASES[case].items()}
    ctx = _context(batch, **overrides)
    expected = reference.plan(ctx, generator=torch.Generator().manual_seed(3))
    got = onnx.plan_with_draws(ctx, *_torch_draws(onnx, batch, 3))
    _assert_same_plan(got, expected)
    # warm-started from that plan 0.5 s later: the previous plan shifted one step, its term in the cost
    warm = replace(ctx, previous=expected, previous_shift_s=0.5)
    expected_warm = reference.plan(warm, generator=torch.Generator().manual_seed(4))
    _assert_same_plan(onnx.plan_with_draws(warm, *_torch_draws(onnx, batch, 4)), expected_warm)


def test_mppi_from_the_best_proposal_over_two_iterations(nav_run: Path) -> None:
    """The `best` rule draws no proposal axis, and each MPPI iteration takes its own slice of `noise`."""
    from imlectl.export.onnx_nav import nav_plan_bytes
    from imlectl.models.registry import load_model
    from imlectl.planners.imle_nav import IMLEMPPIPlanner, proposal_mppi
    from imlectl.planners.onnx_nav import OnnxNavPlanner

    model, info = load_model(nav_run)
    mppi = replace(proposal_mppi(), proposals="best", iterations=2)
    onnx = OnnxNavPlanner(nav_plan_bytes(model, info, "imle-mppi", K, mppi=mppi))
    assert onnx.info.noise_shape == (2, 32, 6, 2) and onnx.proposal_rule == "best"
    ctx = _context(2, steps_left=9)
    expected = IMLEMPPIPlanner(model, info, K, mppi=mppi).plan(ctx, generator=torch.Generator().manual_seed(1))
    _assert_same_plan(onnx.plan_with_draws(ctx, *_torch_draws(onnx, 2, 1)), expected)


def test_metadata_and_seeded_draws(exported: dict[str, Path]) -> None:
    from imlectl.control.nav_cost_config import NavCostConfig
    from imlectl.planners.imle_nav import proposal_mppi
    from imlectl.planners.onnx_nav import OnnxNavPlanner

    mppi = OnnxNavPlanner(exported["imle-mppi"])
    assert (mppi.info.planner, mppi.num_candidates, mppi.horizon, mppi.dt_s) == ("imle-mppi", K, 20, 0.4)
    assert mppi.cost == NavCostConfig() and mppi.mppi == proposal_mppi() and mppi.proposal_rule == "per-proposal"
    assert mppi.info.noise_shape == (1, K, 32, 6, 2)  # 32 perturbations per proposal at 6 knots
    imle = OnnxNavPlanner(exported["imle"])
    assert imle.mppi is None and imle.info.noise_shape == () and imle.info.layout.max_neighbours == 4
    ctx = _context(2)
    a = mppi.plan(ctx, generator=mppi.random_source(1))
    b = mppi.plan(ctx, generator=torch.Generator().manual_seed(1))  # a torch generator seeds a numpy one
    assert np.array_equal(a.trajectory, b.trajectory) and a.candidates.shape == (2, K, 20, 4)
    assert a.timings.generate_ms > 0 and a.timings.refine_ms == 0


def test_a_run_folder_is_exported_in_memory(nav_run: Path, exported: dict[str, Path]) -> None:
    from imlectl.control.nav_cost_config import NavCostConfig
    from imlectl.planners.registry import build_planner

    from_run = build_planner("imle-onnx", nav_run, K, cost=NavCostConfig())  # the imle plan, exported in memory
    from_file = build_planner("imle-onnx", exported["imle"], cost=NavCostConfig())
    a = from_run.plan(_context(2), generator=np.random.default_rng(5))
    b = from_file.plan(_context(2), generator=np.random.default_rng(5))
    assert np.array_equal(a.candidates, b.candidates) and np.array_equal(a.trajectory, b.trajectory)


def test_the_server_plans_without_torch(exported: dict[str, Path]) -> None:
    """`imlectl serve` on the exported imle-mppi plan in a process where `import torch` fails."""
    from imlectl.client import PlanClient

    script = """
import atexit, sys
sys.modules["torch"] = None  # any `import torch` now raises ImportError
atexit.register(lambda: print("torch loaded:", any(n.split(".")[0] == "torch" and m for n, m in sys.modules.items())))
from imlectl.cli import main
main(sys.argv[1:])
"""
    command = [sys.executable, "-c", script, "serve", "--planner", "imle-onnx", "--checkpoint"]
    command += [str(exported["imle-mppi"]), "--bind", "tcp://127.0.0.1:*", "--rate", "2"]
    env = os.environ | {"PYTHONUNBUFFERED": "1", "COLUMNS": "300"}
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        address = None
        assert process.stdout is not None
        lines = []
        for line in process.stdout:
            lines.append(line)
            if " on tcp://" in line:
                address = line.split(" on ")[1].split()[0]
                break
        assert address is not None, "".join(lines)
        with PlanClient(address, timeout_ms=60_000) as client:
            pong = client.ping()
            first = client.plan([0, 0, 0.5, 0], [4, 0], PEDESTRIAN, stamp=0.0)
            warm = client.plan([0.2, 0, 0.5, 0], [4, 0], [], stamp=0.4, steps_left=5)
    finally:
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=60)
    assert process.returncode == 0, output
    assert (pong["planner"], pong["candidates"], pong["horizon"]) == ("imle-onnx", K, 20)
    assert first.trajectory.shape == warm.trajectory.shape == (20, 4) and not first.stale
    assert np.allclose(first.trajectory[0, :2], 0.4 * first.control, atol=1e-4)  # p_1 = p_0 + dt u_0
    assert "stopped: 2 plans" in output and "torch loaded: False" in output


@pytest.fixture(scope="module")
def maze_onnx(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Maze2D generator's .onnx (random weights)."""
    from imlectl.config import resolve_preset
    from imlectl.datasets.normalization import LimitsNormalizer
    from imlectl.export import onnx_model_bytes
    from imlectl.models.checkpoint import CheckpointInfo
    from imlectl.models.imle import IMLEGenerator

    run = resolve_preset("maze2d-umaze", ["model.base_dim=8", "model.cond_dim=16", "model.groups=4"])
    limits = LimitsNormalizer(np.zeros(6, np.float32), np.ones(6, np.float32))
    info = CheckpointInfo(run, "imle", "maze2d-umaze-v1", 4, 6, 8, limits, 0, 0, "0" * 64)
    out = tmp_path_factory.mktemp("maze") / "maze.onnx"
    out.write_bytes(onnx_model_bytes(IMLEGenerator.from_info(info), info))
    return out


def test_bad_inputs_are_one_error_line(
    capsys: pytest.CaptureFixture, nav_run: Path, exported: dict[str, Path], maze_onnx: Path, tmp_path: Path
) -> None:
    from imlectl.errors import ConfigError
    from imlectl.planners.onnx_nav import OnnxNavPlanner
    from imlectl.planners.onnx_runtime import OnnxIMLEPlanner

    plan = str(exported["imle"])
    serve = ["serve", "--bind", "tcp://127.0.0.1:*"]
    assert "a Maze2D generator (maze2d-umaze-v1); a navigation planner needs the exported plan" in one_error_line(
        capsys, *serve, "--planner", "imle-onnx", "--checkpoint", str(maze_onnx)
    )
    assert "the checkpoint plans H 20 at dt 0.4 s; leave --horizon and --dt unset" in one_error_line(
        capsys, *serve, "--planner", "imle-onnx", "--checkpoint", plan, "--horizon", "30"
    )
    assert f"--candidates {K} is fixed in {plan}'s graph" in one_error_line(
        capsys, *serve, "--planner", "imle-onnx", "--checkpoint", plan, "--candidates", "5"
    )
    assert "--cost is fixed" in one_error_line(
        capsys, *serve, "--planner", "imle-onnx", "--checkpoint", plan, "--cost", "goal_weight=1"
    )
    assert "runs with --planner imle-onnx" in one_error_line(capsys, *serve, "--planner", "imle", "--checkpoint", plan)
    export = ["export", "onnx", "--checkpoint", str(nav_run), "--out", str(tmp_path / "x.onnx")]
    assert "--opset: a navigation plan is exported at opset 18" in one_error_line(capsys, *export, "--opset", "17")
    assert "--planner mppi cannot be exported" in one_error_line(capsys, *export, "--planner", "mppi")
    quantized = ("--quantize", "int8", "--calibration", str(tmp_path))
    assert "--quantize: a navigation plan is exported in float32 only" in one_error_line(capsys, *export, *quantized)
    assert not (tmp_path / "x.onnx").exists()
    with pytest.raises(ConfigError, match="trained for H 20 at dt 0.4 s; the scenes have H 30"):
        OnnxNavPlanner(plan).plan(_context(1, horizon=30))
    with pytest.raises(ConfigError, match="the exported plan of a navigation run"):
        OnnxIMLEPlanner(plan)
