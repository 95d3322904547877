"""Every memory layout computes the same function and gradients as channels-first (imlectl/models/unet.py)."""

import pytest
import torch
from torch import nn

from imlectl.config import UNetConfig, ValueConfig
from imlectl.models import time_major
from imlectl.models.imle import IMLEGenerator
from imlectl.models.unet import set_layout
from imlectl.models.value import ValueFunction

CONFIG = UNetConfig(base_dim=8, dim_mults=(1, 2, 4), latent_dim=3, cond_dim=16, groups=4)


def _perturbed_film(model: nn.Module) -> nn.Module:
    """FiLM starts as the identity; random linears so every path of the blocks is exercised."""
    torch.manual_seed(0)
    for module in model.modules():
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, std=0.5)
    return model.train()


def _outputs_and_grads(model: nn.Module, layout: str, *inputs: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
    set_layout(model, layout)
    model.zero_grad()
    out = model(*inputs)
    out.square().sum().backward()
    return out.detach(), [p.grad.clone() for p in model.parameters()]


@pytest.mark.parametrize("layout", ["channels-last", "time-major"])
def test_generator_layouts_match_channels_first(layout: str) -> None:
    torch.manual_seed(0)
    model = _perturbed_film(IMLEGenerator(CONFIG, horizon=16, transition_dim=6, condition_dim=8))
    z, cond = torch.randn(3, 3, 16), torch.randn(3, 8)
    out_cf, grads_cf = _outputs_and_grads(model, "channels-first", z, cond)
    out, grads = _outputs_and_grads(model, layout, z, cond)
    assert out.shape == (3, 16, 6) and out.is_contiguous()
    assert torch.allclose(out_cf, out, atol=1e-5)
    assert all(torch.allclose(a, b, atol=1e-4) for a, b in zip(grads_cf, grads, strict=True))


@pytest.mark.parametrize("layout", ["channels-last", "time-major"])
def test_value_function_layouts_match_channels_first(layout: str) -> None:
    torch.manual_seed(0)
    value = _perturbed_film(ValueFunction(ValueConfig(base_dim=8, dim_mults=(1, 2, 4)), CONFIG, 16, 5))
    x, t = torch.randn(4, 16, 5), torch.tensor([0, 3, 7, 1])
    out_cf, grads_cf = _outputs_and_grads(value, "channels-first", x, t)
    out, grads = _outputs_and_grads(value, layout, x, t)
    assert out.shape == (4,)
    assert torch.allclose(out_cf, out, atol=1e-5)
    assert all(torch.allclose(a, b, atol=1e-4) for a, b in zip(grads_cf, grads, strict=True))


@pytest.mark.parametrize(
    "conv",
    [
        nn.Conv1d(6, 5, 5, padding=2),
        nn.Conv1d(6, 5, 3, stride=2, padding=1),
        nn.Conv1d(6, 5, 1),
        nn.Conv1d(6, 5, 4, stride=3, padding=0, bias=False),
        nn.ConvTranspose1d(6, 5, 4, stride=2, padding=1),
        nn.ConvTranspose1d(6, 5, 3, stride=3, padding=0),
    ],
    ids=["k5", "k3-stride2", "k1", "k4-stride3-nobias", "transposed-k4-s2", "transposed-k3-s3"],
)
@pytest.mark.parametrize("length", [9, 16])
def test_time_major_convolution_matches_torch(conv: nn.Module, length: int) -> None:
    x = torch.randn(2, 6, length)
    expected = conv(x).transpose(1, 2)
    assert torch.allclose(time_major.conv(conv, x.transpose(1, 2)), expected, atol=1e-5)


def test_time_major_rejects_transposed_convolutions_it_cannot_express() -> None:
    with pytest.raises(ValueError, match="kernel - 2"):
        time_major.conv(nn.ConvTranspose1d(4, 4, 5, stride=2, padding=1), torch.randn(1, 8, 4))


def test_time_major_group_norm_matches_torch() -> None:
    norm = nn.GroupNorm(4, 12)
    nn.init.normal_(norm.weight)
    nn.init.normal_(norm.bias)
    x = 3.0 * torch.randn(2, 12, 10) + 1.0
    assert torch.allclose(time_major.group_norm(norm, x.transpose(1, 2)), norm(x).transpose(1, 2), atol=1e-5)


@pytest.mark.parametrize("layout", ["channels-first", "channels-last", "time-major"])
def test_a_shared_condition_is_the_repeated_condition(layout: str) -> None:
    """B_c conditions for B = B_c K inputs (imlectl/models/conditioning.py): the same as each row repeated K times."""
    torch.manual_seed(0)
    model = _perturbed_film(IMLEGenerator(CONFIG, horizon=16, transition_dim=6, condition_dim=8)).eval()
    value = _perturbed_film(ValueFunction(ValueConfig(base_dim=8, dim_mults=(1, 2, 4)), CONFIG, 16, 5)).eval()
    set_layout(model, layout)
    set_layout(value, layout)
    z, cond, x = torch.randn(6, 3, 16), torch.randn(2, 8), torch.randn(6, 16, 5)
    with torch.no_grad():
        torch.testing.assert_close(model(z, cond), model(z, cond.repeat_interleave(3, dim=0)))
        torch.testing.assert_close(value(x, torch.tensor(2)), value(x, torch.full((6,), 2)))
        with pytest.raises(ValueError, match="4 condition rows do not divide a batch of 6"):
            model(z, torch.randn(4, 8))
