"""Network precisions (imlectl/models/precision.py): "mixed" multiplies only the wide convolutions in bfloat16."""

import pytest
import torch
from torch import nn

from imlectl.config import UNetConfig
from imlectl.errors import ConfigError
from imlectl.evaluation.bench import bench_cases
from imlectl.models import time_major
from imlectl.models.imle import IMLEGenerator
from imlectl.models.precision import check_precision, set_precision
from imlectl.models.time_major import WIDE_CHANNELS
from imlectl.models.unet import LayoutNetwork, set_layout

# nav-h20's shape, small: a narrow level (32 channels) and a wide one (WIDE_CHANNELS)
CONFIG = UNetConfig(base_dim=32, dim_mults=(1, 4), latent_dim=4, cond_dim=16, groups=8)


def _generator() -> IMLEGenerator:
    torch.manual_seed(0)
    model = IMLEGenerator(CONFIG, horizon=8, transition_dim=2, condition_dim=6).eval()
    for module in model.modules():  # FiLM starts as the identity; random so the condition matters
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, std=0.5)
    return model


def test_mixed_sets_the_networks_wide_gemm_dtype_and_keeps_float32_weights() -> None:
    model = set_precision(_generator(), "mixed")
    networks = [m for m in model.modules() if isinstance(m, LayoutNetwork)]
    assert networks and all(m.wide_gemm_dtype == torch.bfloat16 for m in networks)
    convs = [m for m in model.modules() if isinstance(m, nn.Conv1d | nn.ConvTranspose1d)]
    assert 0 < sum(m.in_channels >= WIDE_CHANNELS for m in convs) < len(convs)  # some wide, some narrow
    assert all(p.dtype == torch.float32 for p in model.parameters())
    set_precision(model, "fp32")
    assert all(m.wide_gemm_dtype is None for m in networks)


def test_mixed_output_is_float32_and_within_1e_2_of_fp32() -> None:
    z, cond = torch.randn(16, 4, 8), torch.randn(16, 6)
    model = _generator()
    set_layout(model, "time-major")
    with torch.no_grad():
        reference = model(z, cond)
        set_precision(model, "mixed")
        mixed = model(z, cond)
        rounded = set_precision(_generator(), "bf16")
        set_layout(rounded, "time-major")
        bf16 = rounded(z.bfloat16(), cond.bfloat16()).float()
    assert mixed.dtype == torch.float32
    error = float((mixed - reference).norm() / reference.norm())
    assert 0 < error < 1e-2  # the wide products did run in bfloat16, and stayed close
    assert error < float((bf16 - reference).norm() / reference.norm())


def test_a_wide_product_rounds_its_inputs_to_bfloat16() -> None:
    conv = nn.Conv1d(WIDE_CHANNELS, 4, 3, padding=1)
    x = torch.randn(2, 5, WIDE_CHANNELS)
    rounded_conv = nn.Conv1d(WIDE_CHANNELS, 4, 3, padding=1)
    rounded_conv.load_state_dict({"weight": conv.weight.bfloat16().float(), "bias": conv.bias})
    expected = rounded_conv(x.bfloat16().float().transpose(1, 2)).transpose(1, 2)
    torch.testing.assert_close(time_major.conv(conv, x, torch.bfloat16), expected, atol=3e-2, rtol=1e-2)
    assert not torch.equal(time_major.conv(conv, x, torch.bfloat16), time_major.conv(conv, x))
    narrow = nn.Conv1d(WIDE_CHANNELS - 1, 4, 3, padding=1)  # a narrow one stays in float32
    y = torch.randn(2, 5, WIDE_CHANNELS - 1)
    assert torch.equal(time_major.conv(narrow, y, torch.bfloat16), time_major.conv(narrow, y))


def test_mixed_outside_the_time_major_layout_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="`runtime.dtype` mixed .* `runtime.layout` time-major"):
        check_precision("mixed", "channels-last")
    with pytest.raises(ConfigError, match="unknown dtype 'fp16'; known: fp32, bf16, mixed"):
        check_precision("fp16", "time-major")


def test_int8_keeps_the_torch_network_float32_and_runs_eager_channels_first_on_the_cpu() -> None:
    from imlectl.models.fastest import choose_runtime
    from imlectl.models.runtime import Runtime

    model = set_precision(_generator(), "int8")  # its int8 form is the ONNX graph (imlectl/planners/int8.py)
    assert all(p.dtype == torch.float32 for p in model.parameters())
    runtime = choose_runtime("int8", None, None, "cpu", True, "locomotion")
    assert (runtime.graph, runtime.layout) == ("eager", "channels-first")
    for settings, refusal in (
        ({"layout": "time-major"}, "`runtime.dtype` int8 .* use `runtime.layout` channels-first, not time-major"),
        ({"graph": "compiled"}, "`runtime.dtype` int8 runs the network on ONNX Runtime; `runtime.graph` compiled"),
        ({"device": "cuda"}, "`runtime.dtype` int8 runs on the CPU; `runtime.device` cuda is not supported"),
    ):
        with pytest.raises(ConfigError, match=refusal):
            Runtime("int8", **settings)


def test_bench_runs_mixed_only_in_the_time_major_layout() -> None:
    cases = bench_cases(["imle"], [64], ["fp32", "mixed"], ["compiled"], ["channels-last", "time-major"])
    assert [(c.dtype, c.layout) for c in cases] == [
        ("fp32", "channels-last"),
        ("fp32", "time-major"),
        ("mixed", "time-major"),
    ]
    with pytest.raises(ConfigError, match="`runtime.layout` time-major"):
        bench_cases(["imle"], [64], ["mixed"], ["eager"], ["channels-first"])
