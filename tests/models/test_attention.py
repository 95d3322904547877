"""The U-Net's optional linear attention (imlectl/models/attention.py; Diffuser's halfcheetah network)."""

import pytest
import torch
from torch import nn

from imlectl.config import UNetConfig, resolve_preset
from imlectl.errors import ConfigError
from imlectl.models.attention import LinearAttentionBlock
from imlectl.models.imle import IMLEGenerator
from imlectl.models.unet import set_layout

CONFIG = UNetConfig(base_dim=8, dim_mults=(1, 4, 8), latent_dim=3, cond_dim=16, groups=4, attention=True)


def _randomised(module: nn.Module) -> nn.Module:
    """Random weights everywhere (FiLM and the attention output start near the identity or zero otherwise)."""
    torch.manual_seed(0)
    with torch.no_grad():
        for param in module.parameters():
            param.normal_(0.0, 0.3)
    return module


def test_attention_is_a_layer_per_level_and_the_middle_and_absent_without_it() -> None:
    with_attention = IMLEGenerator(CONFIG, horizon=4, transition_dim=23, condition_dim=17)
    blocks = [m for m in with_attention.modules() if isinstance(m, LinearAttentionBlock)]
    assert len(blocks) == 3 + 1 + 2  # Diffuser: after each down level's blocks, in the middle, after each up level's
    plain = IMLEGenerator(UNetConfig(base_dim=8, dim_mults=(1, 4, 8), latent_dim=3, cond_dim=16, groups=4), 4, 23, 17)
    assert not any("attention" in name for name in plain.state_dict())  # earlier checkpoints load unchanged
    assert set(plain.state_dict()) < set(with_attention.state_dict())


def test_linear_attention_is_equivariant_to_reordering_time() -> None:
    block = _randomised(LinearAttentionBlock(16))
    x = torch.randn(2, 16, 9)
    order = torch.randperm(9)
    out = block(x)
    assert torch.allclose(block(x[:, :, order]), out[:, :, order], atol=1e-5)
    assert not torch.allclose(out, x, atol=1e-3)  # it does something


def test_linear_attention_mixes_information_across_time() -> None:
    block = _randomised(LinearAttentionBlock(16))
    x = torch.randn(1, 16, 9)
    moved = x.clone()
    moved[:, :, 8] += torch.randn(16)  # change the last step only
    assert not torch.allclose(block(moved)[:, :, 0], block(x)[:, :, 0], atol=1e-4)  # the first step sees it


def test_channels_last_gives_the_channels_first_output() -> None:
    model = _randomised(IMLEGenerator(CONFIG, horizon=4, transition_dim=23, condition_dim=17)).eval()
    z, cond = torch.randn(5, 3, 4), torch.randn(5, 17)
    with torch.no_grad():
        expected = model(z, cond)
        set_layout(model, "channels-last")
        assert torch.allclose(model(z, cond), expected, atol=1e-4)


def test_the_time_major_layout_refuses_attention_in_one_line() -> None:
    model = IMLEGenerator(CONFIG, horizon=4, transition_dim=23, condition_dim=17)
    with pytest.raises(ConfigError, match="model.attention: the time-major layout has no attention path"):
        set_layout(model, "time-major")


def test_the_halfcheetah_presets_are_diffusers_halfcheetah_network() -> None:
    for preset in ("loco-halfcheetah", "diffuser-loco-halfcheetah"):
        config = resolve_preset(preset)
        assert config.task.horizon == 4 and config.model.dim_mults == (1, 4, 8) and config.model.attention
        assert config.value.dim_mults == (1, 4, 8) and config.value.t_stopgrad == 4
    assert not resolve_preset("loco-hopper").model.attention
