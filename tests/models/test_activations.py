"""The closed-form Mish is Mish: values and gradients against torch's own, inference and training paths."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from imlectl.models.activations import Mish, mish


def test_mish_matches_float64_mish_over_the_float32_range_that_matters() -> None:
    x = torch.linspace(-100, 100, 400_001)
    reference = F.mish(x.double())
    with torch.inference_mode():
        assert (mish(x).double() - reference).abs().max() < 2e-6
    assert (mish(x.requires_grad_()).detach().double() - reference).abs().max() < 2e-6


def test_mish_gradient_is_the_exact_one() -> None:
    x = torch.randn(4096, dtype=torch.float64, requires_grad=True) * 8
    ours = torch.autograd.grad(mish(x).sum(), x)[0]
    theirs = torch.autograd.grad(F.mish(x).sum(), x)[0]
    assert torch.allclose(ours, theirs, atol=1e-12)


def test_mish_leaves_its_input_alone_and_the_module_has_no_state() -> None:
    x = torch.randn(3, 8, 5)
    before = x.clone()
    with torch.no_grad():
        Mish()(x)
    assert torch.equal(x, before)
    assert Mish().state_dict() == {}
