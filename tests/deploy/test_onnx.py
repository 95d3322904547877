"""ONNX export and the ONNX Runtime planner: parity with torch, torch-free import, eval, errors.

Needs the deploy extra (onnx, onnxruntime), which cannot share an environment with the eth extra:
run with `.venv-deploy/bin/python -m pytest -q -m deploy tests/deploy` (docs/deploy.md). Elsewhere these
tests are collected (onnx and onnxruntime are imported inside them), deselected by `-m "not deploy"`, and
skipped by a plain run.
"""

from __future__ import annotations

import subprocess
import sys
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest
import torch
from cli_helpers import one_error_line

from imlectl.planners.base import PlanContext

_DEPLOY_EXTRA = find_spec("onnx") is not None and find_spec("onnxruntime") is not None
pytestmark = [
    pytest.mark.deploy,
    # A plain `pytest` in the main environment (CI's) skips these instead of failing on the missing extra.
    pytest.mark.skipif(not _DEPLOY_EXTRA, reason="needs the deploy extra: run in .venv-deploy (docs/deploy.md)"),
]

PARITY_ATOL = 1e-4  # max abs error, float32, the parity bar (docs/deploy.md)


@pytest.fixture(scope="module")
def exported(tiny_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from imlectl.export import export_onnx

    return export_onnx(tiny_run, tmp_path_factory.mktemp("onnx") / "tiny.onnx", num_candidates=4)


def _contexts(batch: int, seed: int = 0) -> PlanContext:
    from imlectl.envs.maze2d import Maze2DEnv

    env = Maze2DEnv("umaze")
    rng = np.random.default_rng(seed)
    obs = np.stack([env.reset(rng) for _ in range(batch)]).astype(np.float32)
    goal = np.tile(np.concatenate([env.target, np.zeros(2)]).astype(np.float32), (batch, 1))
    return PlanContext(obs, goal)


@pytest.mark.parametrize("batch", [1, 8])
def test_forward_round_trips_within_1e4(tiny_run: Path, exported: Path, batch: int) -> None:
    from imlectl.models.registry import load_model
    from imlectl.planners.onnx_runtime import create_session

    model, info = load_model(tiny_run)
    gen = torch.Generator().manual_seed(batch)
    z = torch.randn(batch, model.latent_dim, model.horizon, generator=gen)
    cond = torch.rand(batch, info.condition_dim, generator=gen) * 2 - 1
    with torch.no_grad():
        reference = model(z, cond).numpy()
    out = create_session(exported).run(None, {"z": z.numpy(), "cond": cond.numpy()})[0]
    assert out.shape == reference.shape == (batch, model.horizon, info.transition_dim)
    assert np.abs(out - reference).max() < PARITY_ATOL


def test_metadata_describes_the_run(tiny_run: Path, exported: Path) -> None:
    from imlectl.models.checkpoint import read_checkpoint_info
    from imlectl.planners.onnx_runtime import read_onnx_info

    info, meta = read_checkpoint_info(tiny_run), read_onnx_info(exported)
    assert (meta.env, meta.step, meta.num_candidates, meta.family) == (info.env, info.step, 4, "imle")
    assert (meta.observation_dim, meta.transition_dim, meta.condition_dim) == (4, 6, 8)
    assert (meta.latent_dim, meta.horizon) == (info.run.model.latent_dim, info.run.task.horizon)
    assert np.array_equal(meta.normalizer_low, info.normalizer.low)
    assert np.array_equal(meta.normalizer_high, info.normalizer.high)


@pytest.mark.parametrize("batch", [1, 3])
def test_ort_planner_matches_torch_planner_on_the_same_latents(tiny_run: Path, exported: Path, batch: int) -> None:
    from imlectl.planners.onnx_runtime import OnnxIMLEPlanner
    from imlectl.planners.registry import build_planner

    torch_planner = build_planner("imle", tiny_run, num_candidates=4)
    ort_planner = OnnxIMLEPlanner(exported)
    assert ort_planner.num_candidates == torch_planner.num_candidates == 4
    ctx = _contexts(batch)
    expected = torch_planner.plan(ctx, generator=torch.Generator().manual_seed(7))
    info = torch_planner.model
    latents = torch.randn((batch * 4, info.latent_dim, info.horizon), generator=torch.Generator().manual_seed(7))
    got = ort_planner.plan_with_latents(ctx, latents.numpy())
    assert got.trajectory.shape == expected.trajectory.shape == (batch, info.horizon, 6)
    assert np.abs(got.candidates - expected.candidates).max() < PARITY_ATOL
    assert np.abs(got.trajectory - expected.trajectory).max() < PARITY_ATOL
    assert np.array_equal(got.costs.argmin(1), expected.costs.argmin(1))
    assert got.timings.generate_ms > 0 and got.timings.refine_ms == 0


def test_seeded_plans_repeat_and_reuse_buffers(exported: Path) -> None:
    from imlectl.planners.onnx_runtime import OnnxIMLEPlanner

    planner = OnnxIMLEPlanner(exported, num_candidates=5)
    ctx = _contexts(2)
    a = planner.plan(ctx, generator=np.random.default_rng(1))
    buffer = planner._latents
    b = planner.plan(ctx, generator=np.random.default_rng(1))
    torch_generator = torch.Generator().manual_seed(1)  # the evaluation loop's kind
    c = planner.plan(ctx, generator=torch_generator)
    assert planner._latents is buffer  # same batch: no reallocation
    assert np.array_equal(a.trajectory, b.trajectory) and np.array_equal(a.trajectory, c.trajectory)
    # a receding-horizon loop passes one generator to every plan: its draws advance, as torch's would
    d = planner.plan(ctx, generator=torch_generator)
    assert not np.array_equal(c.candidates, d.candidates)
    assert np.array_equal(planner.plan(ctx, generator=torch.Generator().manual_seed(1)).trajectory, a.trajectory)
    assert a.candidates.shape == (2, 5, 32, 6) and not np.shares_memory(a.candidates, b.candidates)
    assert planner.plan(_contexts(1)).trajectory.shape == (1, 32, 6)


def test_run_folder_and_exported_file_plan_alike(tiny_run: Path, exported: Path) -> None:
    from imlectl.planners.registry import build_planner

    from_run = build_planner("imle-onnx", tiny_run, num_candidates=4)  # exported in memory
    from_file = build_planner("imle-onnx", exported)
    ctx = _contexts(2)
    a = from_run.plan(ctx, generator=np.random.default_rng(3))
    b = from_file.plan(ctx, generator=np.random.default_rng(3))
    assert np.array_equal(a.candidates, b.candidates)


def test_planner_module_runs_with_torch_blocked(exported: Path) -> None:
    script = f"""
import sys
sys.modules["torch"] = None  # any `import torch` now raises ImportError
import numpy as np
from imlectl.planners.base import PlanContext
from imlectl.planners.onnx_runtime import OnnxIMLEPlanner
planner = OnnxIMLEPlanner({str(exported)!r})
obs = np.array([[1.0, 1.0, 0.0, 0.0]], np.float32)
goal = np.array([[1.0, 3.0, 0.0, 0.0]], np.float32)
plan = planner.plan(PlanContext(obs, goal), generator=np.random.default_rng(0))
assert plan.trajectory.shape == (1, 32, 6), plan.trajectory.shape
assert "torch" not in [name.split(".")[0] for name, mod in sys.modules.items() if mod is not None]
print("ok")
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_eval_with_the_onnx_planner_writes_an_evaluation(exported: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from imlectl.cli import app
    from imlectl.evaluation.results import read_evaluation

    out = tmp_path / "ev"
    args = ["eval", "--planner", "imle-onnx", "--task", "maze2d-umaze", "--checkpoint", str(exported)]
    result = CliRunner().invoke(app, [*args, "--out", str(out), "--episodes", "2"])
    assert result.exit_code == 0, result.output
    ev = read_evaluation(out)
    assert ev.summary.episodes == 2 == ev.episodes.num_rows
    assert ev.config["planner"] == "imle-onnx" and ev.config["num_candidates"] == 4 and ev.config["threads"] == 1
    assert ev.rollouts["plans"].shape == (2, 32, 6) and ev.rollouts["candidates"].shape == (2, 4, 32, 6)


def test_export_cli_writes_the_file(tiny_run: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from imlectl.cli import app
    from imlectl.planners.onnx_runtime import read_onnx_info

    out = tmp_path / "cli.onnx"
    result = CliRunner().invoke(app, ["export", "onnx", "--checkpoint", str(tiny_run), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert read_onnx_info(out).num_candidates == 1  # the preset's plan.num_candidates
    assert [p.name for p in tmp_path.iterdir()] == ["cli.onnx"]  # no temporary left behind


def test_export_of_a_bad_checkpoint_is_one_error_line(capsys, tmp_path: Path) -> None:
    out = tmp_path / "x.onnx"
    line = one_error_line(capsys, "export", "onnx", "--checkpoint", str(tmp_path / "nope"), "--out", str(out))
    assert "nope: no such artifact folder" in line
    assert not out.exists()


def test_bad_onnx_inputs_are_one_error_line(capsys, tiny_run: Path, exported: Path, tmp_path: Path) -> None:
    assert "--out must be a .onnx file" in one_error_line(
        capsys, "export", "onnx", "--checkpoint", str(tiny_run), "--out", str(tmp_path / "x.bin")
    )
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    ev = ["eval", "--task", "maze2d-umaze", "--out", str(tmp_path / "ev")]
    assert "junk.onnx: not a loadable ONNX model" in one_error_line(
        capsys, *ev, "--planner", "imle-onnx", "--checkpoint", str(junk)
    )
    assert "runs with --planner imle-onnx" in one_error_line(
        capsys, *ev, "--planner", "imle", "--checkpoint", str(exported)
    )
    assert "--dtype bf16 is not supported" in one_error_line(
        capsys, *ev, "--planner", "imle-onnx", "--checkpoint", str(exported), "--dtype", "bf16"
    )


def test_unknown_planner_lists_imle_onnx() -> None:
    from imlectl.errors import ConfigError
    from imlectl.planners.registry import planner_spec

    with pytest.raises(ConfigError, match="known planners: .*imle-onnx"):
        planner_spec("nope")
