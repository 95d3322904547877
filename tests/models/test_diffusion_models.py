"""The diffusion and flow networks: shapes, time and condition inputs, registry builders, inpainting."""

import numpy as np
import pytest
import torch
from conftest import TINY

from imlectl.config import resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.diffusion import TemporalDenoiser, endpoint_inpainting
from imlectl.models.flow import TemporalVelocityField
from imlectl.models.registry import build_model


def _info(family: str, *overrides: str) -> CheckpointInfo:
    preset = "diffuser-maze2d-umaze" if family == "diffusion" else "cfm-maze2d-umaze"
    low, high = np.zeros(6, np.float32), np.ones(6, np.float32)
    run = resolve_preset(preset, [*TINY, *overrides])
    return CheckpointInfo(run, family, "maze2d-umaze-v1", 4, 6, 8, LimitsNormalizer(low, high), 0, 0, "0" * 64)


def _perturb_film(model: torch.nn.Module) -> torch.nn.Module:
    torch.manual_seed(0)
    for module in model.modules():  # FiLM starts as the identity; perturb it so that its inputs matter
        if isinstance(module, torch.nn.Linear):
            torch.nn.init.normal_(module.weight, std=0.5)
    return model.eval()


@pytest.mark.parametrize(("family", "cls"), [("diffusion", TemporalDenoiser), ("cfm", TemporalVelocityField)])
def test_registry_builds_each_family_with_the_checkpoints_shapes(family: str, cls: type) -> None:
    model = build_model(_info(family))
    assert type(model) is cls
    x = torch.randn(3, 32, 6)
    t = torch.tensor([0, 5, 15]) if family == "diffusion" else torch.tensor([0.0, 0.5, 0.98])
    assert model(x, t, torch.randn(3, 8)).shape == (3, 32, 6)
    assert model(x, t[1]).shape == (3, 32, 6)  # one time for the whole batch; no condition needed


def test_the_time_input_changes_the_output() -> None:
    model = _perturb_film(build_model(_info("diffusion")))
    x = torch.randn(1, 32, 6)
    assert not torch.allclose(model(x, torch.tensor([1])), model(x, torch.tensor([12])))
    flow = _perturb_film(build_model(_info("cfm")))
    assert not torch.allclose(flow(x, torch.tensor([0.9])), flow(x, torch.tensor([0.92])))  # tau is scaled up


def test_film_condition_is_fed_only_when_configured() -> None:
    x, t = torch.randn(1, 32, 6), torch.tensor([3])
    fed = _perturb_film(build_model(_info("diffusion", "diffusion.film_condition=true")))
    assert not torch.allclose(fed(x, t, torch.zeros(1, 8)), fed(x, t, torch.ones(1, 8)))
    with pytest.raises(ValueError, match="needs a condition"):
        fed(x, t)
    inpaint_only = _perturb_film(build_model(_info("diffusion")))
    assert torch.equal(inpaint_only(x, t, torch.zeros(1, 8)), inpaint_only(x, t, torch.ones(1, 8)))


def test_a_bfloat16_network_runs_on_bfloat16_inputs() -> None:
    model = build_model(_info("cfm")).to(torch.bfloat16)
    out = model(torch.randn(2, 32, 6, dtype=torch.bfloat16), torch.tensor([0.5, 0.9]))
    assert out.dtype == torch.bfloat16 and out.shape == (2, 32, 6)


def test_endpoint_inpainting_writes_only_the_first_and_last_observation() -> None:
    start, goal = torch.randn(2, 4), torch.randn(2, 4)
    known = endpoint_inpainting(start, goal, horizon=8, transition_dim=6)
    x = torch.randn(2, 8, 6)
    y = known.apply(x)
    assert torch.equal(y[:, 0, :4], start) and torch.equal(y[:, -1, :4], goal)
    assert torch.equal(y[:, 1:-1], x[:, 1:-1]) and torch.equal(y[:, [0, -1], 4:], x[:, [0, -1], 4:])
    assert int(known.mask.sum()) == 8
