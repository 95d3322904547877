"""Navigation baselines (cobl, cobl-mppi, cfm, cfm-mppi): guidance on a hand-made scene and UCY evaluation.

Tiny diffusion and CFM runs (10 steps) on the small nav windows, trained by `imlectl train --model diffusion|cfm
--preset nav-h20` (the families' own nav-h20 presets, cobl-nav-h20 and cfm-nav-h20); the planners use fewer
sampling steps than the presets (5 DDIM steps) and 8 samples so that the whole file stays within seconds.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from nav_helpers import TINY_NAV, small_windows

from imlectl.artifacts import read_manifest
from imlectl.cli import main
from imlectl.errors import ConfigError
from imlectl.evaluation.navigation import read_navigation_evaluation
from imlectl.families import canonical_planner, family_config, family_spec
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.models.registry import load_model
from imlectl.planners.cfm_nav import CFMNavPlanner
from imlectl.planners.cobl import CoBLPlanner, GuidanceConfig, guidance_costs
from imlectl.planners.nav_base import NavPlanContext
from imlectl.planners.nav_tensors import cost_scene
from imlectl.planners.registry import PLANNERS, build_planner, planner_spec

TINY_BASELINE = [s for s in TINY_NAV if not s.startswith("imle.")] + ["train.steps=10"]
RUN_SETTINGS = {  # the short preset name: the family's own (cobl-nav-h20, cfm-nav-h20), imlectl/families.py
    "diffusion": ("nav-h20", ["diffusion.num_train_steps=20", "diffusion.sample_steps=5"]),
    "cfm": ("nav-h20", []),
}


def _ok(*args: str) -> None:
    try:
        main(list(args))
    except SystemExit as exit_info:
        assert exit_info.code in (0, None)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> dict[str, Path]:
    """Tiny diffusion and cfm runs trained through `imlectl train` on the small windows."""
    windows = small_windows(tmp_path_factory, project_data)
    out = {}
    for family, (preset, extra) in RUN_SETTINGS.items():
        run = tmp_path_factory.mktemp(f"nav-{family}") / "run"
        settings = [f"--set={s}" for s in [*TINY_BASELINE, *extra]]
        _ok("train", "--model", family, "--preset", preset, "--data", str(windows), "--out", str(run), *settings)
        assert read_manifest(run, "checkpoint").config["step"] == 10
        trained = read_checkpoint_info(run).run
        assert trained == family_config(family, family_spec(family).presets["nav-h20"], [*TINY_BASELINE, *extra])
        out[family] = run
    return out


def _blocked_scene() -> NavPlanContext:
    """Robot at the origin walking +x at 1 m/s, goal 8 m ahead, a pedestrian standing on the line at (3, 0)."""
    return NavPlanContext(
        observation=np.array([[0.0, 0.0, 1.0, 0.0]], np.float32),
        goal=np.array([[8.0, 0.0]], np.float32),
        neighbours=np.array([[[3.0, 0.0, 0.0, 0.0]]], np.float32),
        neighbour_mask=np.array([[True]]),
        ego_history=np.tile(np.array([0.0, 0.0, 1.0, 0.0], np.float32), (1, 9, 1)),
        radius_m=0.5,
        horizon=20,
        dt_s=0.4,
    )


def test_registered() -> None:
    assert PLANNERS["cobl"].families == PLANNERS["cobl-mppi"].families == ("diffusion",)
    assert PLANNERS["cfm"].families == PLANNERS["cfm-mppi"].families == ("cfm",)
    assert "cfm-nav" not in PLANNERS and planner_spec("cfm-nav") is PLANNERS["cfm"]  # an alias, not a planner


@pytest.mark.parametrize("name", ["cfm", "cfm-nav"])
def test_cfm_is_one_planner_on_both_domains(runs: dict[str, Path], name: str) -> None:
    planner = build_planner(name, runs["cfm"], 8)  # a navigation checkpoint: the guided Euler planner
    assert type(planner) is CFMNavPlanner and planner.name == "cfm" and planner.num_candidates == 8
    with pytest.raises(ConfigError, match="needs one of: cfm"):
        build_planner(name, runs["diffusion"])


@pytest.mark.parametrize(("family", "planner_cls"), [("diffusion", CoBLPlanner), ("cfm", CFMNavPlanner)])
def test_guidance_lowers_cbf_clf_cost(runs: dict[str, Path], family: str, planner_cls: type) -> None:
    model, info = load_model(runs[family])
    ctx = _blocked_scene()
    scene = cost_scene(ctx)
    costs = {}
    for iterations in (0, 10):
        planner = planner_cls(model, info, 32, guidance=GuidanceConfig(iterations=iterations))
        with torch.inference_mode():
            controls, guide_ms = planner.sample(ctx, torch.Generator().manual_seed(0))
        cbf, clf = guidance_costs(controls, scene, planner.guidance)
        costs[iterations] = float((cbf + clf).mean())
        assert (guide_ms > 0) == (iterations > 0)
    assert costs[10] < costs[0]


def test_guided_plan_timings_split(runs: dict[str, Path]) -> None:
    model, info = load_model(runs["diffusion"])
    plan = CoBLPlanner(model, info, 8).plan(_blocked_scene(), generator=torch.Generator().manual_seed(0))
    assert plan.trajectory.shape == (1, 20, 4) and plan.candidates.shape == (1, 8, 20, 4)
    assert plan.timings.refine_ms > 0 and plan.timings.generate_ms > 0 and plan.timings.select_ms >= 0
    np.testing.assert_allclose(plan.trajectory[0], plan.candidates[0, plan.costs[0].argmin()])  # lowest nav cost


@pytest.mark.parametrize(
    ("planner", "family"),
    [("cobl", "diffusion"), ("cobl-mppi", "diffusion"), ("cfm", "cfm"), ("cfm-nav", "cfm"), ("cfm-mppi", "cfm")],
)
def test_eval_ucy(runs: dict[str, Path], tmp_path_factory, project_data: Path, tmp_path: Path, planner, family) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    out = tmp_path / planner
    _ok("eval", "--task", "ucy", "--planner", planner, "--checkpoint", str(runs[family]), "--data", str(windows),
        "--scenes", "1", "--batch", "8", "--threads", "1", "--out", str(out))  # fmt: skip
    summary = read_manifest(out, "navigation-evaluation").config["summary"]
    assert summary["planner"] == canonical_planner(planner)  # the alias cfm-nav records cfm
    assert summary["scenes"] == 1 and 0 <= summary["collision_rate_0p5m"] <= 1
    assert summary["protocol"] == "replan" and summary["plans"] == 20  # the default: a plan per data step
    assert np.isfinite(read_navigation_evaluation(out).rollouts["paths"]).all()


def test_guidance_counts_only_the_steps_left() -> None:
    controls = torch.zeros(1, 2, 20, 2, requires_grad=True)
    scene = cost_scene(replace(_blocked_scene(), steps_left=6))
    cbf, clf = guidance_costs(controls, scene, GuidanceConfig())
    (grad,) = torch.autograd.grad((cbf + clf).sum(), controls)
    assert grad[..., :6, :].abs().sum() > 0 and (grad[..., 6:, :] == 0).all()


def test_planner_refuses_other_family(runs: dict[str, Path]) -> None:
    with pytest.raises(ConfigError, match="needs one of: diffusion"):
        build_planner("cobl", runs["cfm"])
    with pytest.raises(ConfigError, match="needs one of: cfm"):
        build_planner("cfm-mppi", runs["diffusion"])
