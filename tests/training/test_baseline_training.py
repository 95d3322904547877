"""The Diffuser and CFM baselines end to end: `imlectl train --model diffusion|cfm`, then `imlectl eval` on Maze2D."""

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from conftest import TINY

from imlectl.cli import main
from imlectl.config import preset_names, resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.datasets.windows import load_windows
from imlectl.evaluation.results import read_evaluation
from imlectl.models.checkpoint import CheckpointInfo, read_checkpoint_info
from imlectl.models.registry import build_model
from imlectl.training.data import WindowTensors
from imlectl.training.families import build_objective

FAMILIES = {"diffusion": ("diffuser-maze2d-umaze", "diffuser"), "cfm": ("cfm-maze2d-umaze", "cfm")}
SHORT = [*TINY, "train.steps=30", "train.checkpoint_every=30", "diffusion.num_train_steps=16"]


def _cli(args: list[str]) -> None:
    """Run the CLI in-process; Typer may end with SystemExit(0)."""
    try:
        main([*args, "--threads", "1"])
    except SystemExit as exc:
        assert exc.code in (0, None), f"imlectl {' '.join(args)} exited with {exc.code}"


@pytest.fixture(scope="module", params=list(FAMILIES))
def baseline_run(
    request: pytest.FixtureRequest, umaze_windows: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, Path]:
    family = request.param
    out = tmp_path_factory.mktemp("baseline") / family  # its own folder: the fixture may be set up more than once
    overrides = [item for override in SHORT for item in ("--set", override)]
    _cli(
        ["train", "--model", family, "--preset", FAMILIES[family][0], "--data", str(umaze_windows)]
        + ["--out", str(out), *overrides]
    )
    return family, out


def test_presets_follow_diffuser_and_the_paper() -> None:
    assert {"diffuser-maze2d-umaze", "diffuser-maze2d-medium", "diffuser-maze2d-large", "cfm-maze2d-umaze"} <= set(
        preset_names()
    )
    umaze = resolve_preset("diffuser-maze2d-umaze")
    assert umaze.model.dim_mults == (1, 4, 8) and umaze.model.base_dim == 32 and umaze.task.horizon == 128
    assert umaze.diffusion.num_train_steps == 64 and not umaze.diffusion.predict_epsilon
    assert umaze.diffusion.loss == "l2" and umaze.train.lr == 2e-4 and umaze.train.batch_size == 32
    assert umaze.train.ema_decay == 0.995 and umaze.train.grad_clip == 0 and umaze.train.warmup_steps == 0
    # Diffuser's trainer: gradient_accumulate_every 2, update_ema_every 10, step_start_ema 2000
    assert (umaze.train.accumulate, umaze.train.ema_every, umaze.train.ema_start) == (2, 10, 2000)
    assert [resolve_preset(f"diffuser-maze2d-{m}").task.horizon for m in ("umaze", "medium", "large")] == [
        128,
        256,
        384,
    ]
    cfm = resolve_preset("cfm-maze2d-umaze")
    assert cfm.flow.schedule == (0.0, 0.5, 0.8, 0.85, 0.9, 0.92, 0.94, 0.96, 0.98, 1.0) and cfm.flow.sample_steps == 9


def test_training_lowers_the_loss(baseline_run: tuple[str, Path]) -> None:
    family, run = baseline_run
    info = read_checkpoint_info(run)
    assert info.family == family and info.step == 30
    log = pq.read_table(run / "train_log.parquet").to_pydict()
    assert log["step"] == [5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
    assert log["loss"][-1] < log["loss"][0]


def test_eval_plans_on_maze2d_with_start_and_goal_inpainted(baseline_run: tuple[str, Path], tmp_path: Path) -> None:
    family, run = baseline_run
    planner = FAMILIES[family][1]
    out = tmp_path / "ev"
    _cli(
        ["eval", "--planner", planner, "--task", "maze2d-umaze", "--checkpoint", str(run), "--out", str(out)]
        + ["--episodes", "2"]
    )
    ev = read_evaluation(out)
    assert ev.summary.episodes == 2 and ev.summary.planner == planner
    plans, paths, targets = ev.rollouts["plans"], ev.rollouts["paths"], ev.rollouts["targets"]
    assert plans.shape == (2, 32, 6)
    np.testing.assert_allclose(plans[:, 0, :4], paths[:, 0], atol=1e-5)  # the plan starts where the ball is
    np.testing.assert_allclose(plans[:, -1, :2], targets, atol=1e-5)  # and ends at rest on the target
    np.testing.assert_allclose(plans[:, -1, 2:4], 0.0, atol=1e-5)


def test_a_planner_refuses_another_familys_checkpoint(baseline_run: tuple[str, Path], tmp_path: Path) -> None:
    family, run = baseline_run
    other = "cfm" if family == "diffusion" else "diffuser"
    with pytest.raises(SystemExit) as exc:
        main(["eval", "--planner", other, "--task", "maze2d-umaze", "--checkpoint", str(run), "--out", str(tmp_path)])
    assert exc.value.code == 2


@pytest.mark.parametrize("family", list(FAMILIES))
def test_window_weights_scale_the_loss(family: str, umaze_windows: Path) -> None:
    config = resolve_preset(FAMILIES[family][0], SHORT)
    data = WindowTensors.from_windows(load_windows(umaze_windows))
    unit = LimitsNormalizer(np.zeros(6, np.float32), np.ones(6, np.float32))  # the network does not use it
    model = build_model(CheckpointInfo(config, family, "maze2d-umaze-v1", 4, 6, 8, unit, 0, 0, "0" * 64))
    losses = []
    for scale in (1.0, 3.0):
        data.weights = torch.full((len(data),), scale)
        loss, metrics = build_objective(family, model, data, config).loss(0, torch.Generator().manual_seed(0))
        assert metrics["loss"] == pytest.approx(float(loss.detach()))
        losses.append(float(loss.detach()))
    assert losses[1] == pytest.approx(3.0 * losses[0], rel=1e-5)
