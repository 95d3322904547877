"""The compiled inference graph computes what the eager network computes, for every shape it meets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from imlectl.config import UNetConfig
from imlectl.errors import ConfigError
from imlectl.models.frozen import CompiledForward, cpp_compiler
from imlectl.models.imle import IMLEGenerator
from imlectl.models.runtime import Runtime
from imlectl.models.unet import set_layout
from imlectl.planners.base import PlanContext
from imlectl.planners.registry import build_planner


@pytest.mark.slow
@pytest.mark.skipif(cpp_compiler() is None, reason="torch.compile on CPU needs a C++ compiler")
@pytest.mark.parametrize("layout", ["channels-first", "channels-last"])
def test_compiled_planner_gives_the_eager_plan(tiny_run: Path, layout: str) -> None:
    ctx = PlanContext(np.array([[1.0, 1.0, 0.0, 0.0]], np.float32), np.array([[3.0, 1.0, 0.0, 0.0]], np.float32))
    planners = [build_planner("imle", tiny_run, 4, Runtime("fp32", graph, layout)) for graph in ("compiled", "eager")]
    plans = [planner.plan(ctx, generator=torch.Generator().manual_seed(3)) for planner in planners]
    np.testing.assert_allclose(plans[0].candidates, plans[1].candidates, atol=1e-5)


@pytest.mark.slow
@pytest.mark.skipif(cpp_compiler() is None, reason="torch.compile on CPU needs a C++ compiler")
def test_compiled_forward_freezes_the_weights_and_keeps_a_graph_per_signature() -> None:
    # a one-level U-Net: this compiles four graphs, and inductor's time grows with the network's depth
    model = IMLEGenerator(UNetConfig(base_dim=8, dim_mults=(1,), cond_dim=16, groups=4), 32, 4, 8).eval()
    set_layout(model, "time-major")  # its weight permutations are what freezing folds away
    compiled = CompiledForward(model)
    inputs = {
        b: (torch.randn(b, model.latent_dim, model.horizon), torch.rand(b, model.condition_dim) * 2 - 1) for b in (2, 3)
    }
    with torch.inference_mode():
        expected = {b: model(*x) for b, x in inputs.items()}
        for batch in (2, 3, 2, 3):  # known signatures skip the guards: each must still find its own graph
            torch.testing.assert_close(compiled(*inputs[batch]), expected[batch], atol=1e-5, rtol=1e-5)
        z, cond = inputs[2]
        strided = z.transpose(0, 2).contiguous().transpose(0, 2)  # same shape and values, other strides
        torch.testing.assert_close(compiled(strided, cond), expected[2], atol=1e-5, rtol=1e-5)
    with torch.no_grad():  # another mode than the inference mode it compiled under
        torch.testing.assert_close(compiled(*inputs[3]), expected[3], atol=1e-5, rtol=1e-5)
    with torch.no_grad():  # time-major GEMMs read these weights permuted: copies made once, when compiling
        for module in model.modules():
            if isinstance(module, torch.nn.Conv1d | torch.nn.ConvTranspose1d) and module.kernel_size[0] > 1:
                module.weight.zero_()
    with torch.inference_mode():
        for batch in (2, 3):
            torch.testing.assert_close(compiled(*inputs[batch]), expected[batch], atol=1e-5, rtol=1e-5)


def test_compiled_graph_without_a_compiler_is_one_clear_error(tiny_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CXX", "")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(ConfigError, match='graph "compiled" needs a C\\+\\+ compiler'):
        build_planner("imle", tiny_run, runtime=Runtime(graph="compiled"))


def test_unknown_graph_is_one_clear_error() -> None:
    with pytest.raises(ConfigError, match="unknown `runtime.graph` 'jit'; known: eager, compiled"):
        Runtime(graph="jit")


def test_the_retired_torchscript_graph_says_what_to_use() -> None:
    with pytest.raises(ConfigError, match="`runtime.graph` frozen .*TorchScript.* is retired; use compiled"):
        Runtime(graph="frozen")
