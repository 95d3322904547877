"""Locomotion planners (score-ranked IMLE, value-guided Diffuser) and the value function, with small networks.

The networks have random weights here (ranking, guidance, inpainting and the shapes do not depend on training;
tests/evaluation/test_locomotion_eval.py trains them on hopper data). The value's gradient is checked to raise
the value it follows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from imlectl.config import resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.diffusion import start_inpainting
from imlectl.models.registry import build_model
from imlectl.models.value import ValueFunction
from imlectl.planners.base import PlanContext
from imlectl.planners.locomotion import LocomotionDiffuserPlanner, LocomotionIMLEPlanner

OBS, ACT, H = 5, 2, 16
SMALL = ["model.base_dim=8", "model.cond_dim=16", "model.groups=4", f"task.horizon={H}", "value.base_dim=8"]


def _networks(preset: str, family: str, *extra: str) -> tuple[torch.nn.Module, ValueFunction, CheckpointInfo]:
    config = resolve_preset(preset, [*SMALL, "model.dim_mults=[1, 2]", "value.dim_mults=[1, 2]", *extra])
    dim = OBS + ACT
    low, high = np.full(dim, -2.0, np.float32), np.full(dim, 2.0, np.float32)
    info = CheckpointInfo(config, family, "test", OBS, dim, OBS, LimitsNormalizer(low, high), 0, 0, "")
    torch.manual_seed(0)
    return build_model(info).eval(), ValueFunction(config.value, config.model, H, dim).eval(), info


def _context(batch: int = 2) -> PlanContext:
    return PlanContext(np.random.default_rng(0).uniform(-1, 1, (batch, OBS)).astype(np.float32))


def test_value_function_maps_trajectories_to_one_value_each() -> None:
    _, value, _ = _networks("loco-hopper", "imle")
    x = torch.randn(3, H, OBS + ACT)
    out = value(x, torch.tensor([0, 5, 9]))
    assert out.shape == (3,)
    assert not torch.allclose(out, value(x, 0.0))  # the step embedding reaches the output


def test_imle_planner_executes_the_highest_value_candidate() -> None:
    model, value, info = _networks("loco-hopper", "imle")
    planner = LocomotionIMLEPlanner(model, value, info, num_candidates=6)
    plan = planner.plan(_context(), generator=torch.Generator().manual_seed(1))
    assert plan.candidates.shape == (2, 6, H, OBS + ACT) and plan.costs.shape == (2, 6)
    normalised = torch.from_numpy(info.normalizer.normalize(plan.candidates.reshape(-1, H, OBS + ACT)))
    with torch.no_grad():
        expected = -value(normalised, 0.0).view(2, 6).numpy()
    np.testing.assert_allclose(plan.costs, expected, atol=1e-4)
    for b in range(2):
        np.testing.assert_array_equal(plan.trajectory[b], plan.candidates[b, plan.costs[b].argmin()])


def test_diffuser_guidance_climbs_the_value_and_stops_below_t_stopgrad() -> None:
    # one small unscaled step: to first order it must raise every sample's value
    small_step = ["value.guide_scale=1e-2", "value.guide_steps=1", "value.scale_grad_by_std=false"]
    model, value, info = _networks("diffuser-loco-hopper", "diffusion", *small_step)
    planner = LocomotionDiffuserPlanner(model, value, info, num_candidates=4)
    start = torch.rand(4, OBS) * 2 - 1
    known = start_inpainting(start, H, OBS + ACT)
    x = known.apply(torch.randn(4, H, OBS + ACT, generator=torch.Generator().manual_seed(2)))
    high_t = planner.sampler.timesteps[0]
    guided, before = planner.guide(x, high_t, known)
    with torch.no_grad():
        after = value(guided, high_t)
    assert before is not None and (after > before).all()
    torch.testing.assert_close(guided[:, 0, :OBS], start)  # the observation stays inpainted
    unchanged, _ = planner.guide(x, torch.tensor(planner.guidance.t_stopgrad - 1), known)
    torch.testing.assert_close(unchanged, x)


def test_diffuser_plan_starts_at_the_observation_and_ranks_by_value() -> None:
    model, value, info = _networks("diffuser-loco-hopper", "diffusion")
    planner = LocomotionDiffuserPlanner(model, value, info, num_candidates=3)
    ctx = _context()
    plan = planner.plan(ctx, generator=torch.Generator().manual_seed(3))
    assert plan.candidates.shape == (2, 3, H, OBS + ACT)
    np.testing.assert_allclose(plan.candidates[:, :, 0, :OBS], np.repeat(ctx.observation[:, None], 3, 1), atol=1e-5)
    assert plan.timings.refine_ms > 0 and plan.timings.generate_ms > 0
    for b in range(2):
        np.testing.assert_array_equal(plan.trajectory[b], plan.candidates[b, plan.costs[b].argmin()])


def test_diffuser_needs_ddpm() -> None:
    model, value, info = _networks("diffuser-loco-hopper", "diffusion", "diffusion.sampler=ddim")
    with pytest.raises(ValueError, match="DDPM"):
        LocomotionDiffuserPlanner(model, value, info, num_candidates=2)


@pytest.mark.parametrize("layout", ["channels-last", "time-major"])
def test_planners_plan_the_same_in_every_memory_layout(layout: str) -> None:
    from imlectl.models.unet import set_layout

    for preset, family, cls in (
        ("loco-hopper", "imle", LocomotionIMLEPlanner),
        ("diffuser-loco-hopper", "diffusion", LocomotionDiffuserPlanner),
    ):
        model, value, info = _networks(preset, family, "diffusion.num_train_steps=5")
        plans = []
        for chosen in ("channels-first", layout):
            set_layout(model, chosen)
            set_layout(value, chosen)
            options = {"graph": "eager"} if cls is LocomotionIMLEPlanner else {}
            planner = cls(model, value, info, num_candidates=3, **options)
            plans.append(planner.plan(_context(), generator=torch.Generator().manual_seed(4)))
        # float32 rounding differs between layouts; Diffuser's steps carry it along
        np.testing.assert_allclose(plans[0].candidates, plans[1].candidates, atol=1e-3)
        np.testing.assert_allclose(plans[0].costs, plans[1].costs, atol=1e-3)
