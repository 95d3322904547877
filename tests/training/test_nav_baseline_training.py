"""The diffusion (CoBL) and CFM families train on navigation windows, FiLM-conditioned on the nav condition."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from nav_helpers import TINY_NAV, small_windows

from imlectl.config import resolve_preset
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.models.registry import load_model
from imlectl.training.run import train_model

TINY_BASELINE = [s for s in TINY_NAV if not s.startswith("imle.")] + ["train.steps=10"]


@pytest.mark.parametrize(("family", "preset"), [("diffusion", "cobl-nav-h20"), ("cfm", "cfm-nav-h20")])
def test_baseline_trains_on_nav_windows(tmp_path_factory, project_data: Path, tmp_path: Path, family, preset) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    config = resolve_preset(preset, TINY_BASELINE)
    section = config.diffusion if family == "diffusion" else config.flow
    assert section.film_condition and not section.inpaint and section.loss == "l1"
    info = train_model(windows, tmp_path / "run", config, seed=0, family=family)
    assert info.step == 10 and info.family == family and info.transition_dim == 2
    saved = read_checkpoint_info(tmp_path / "run")
    layout = saved.navigation.layout
    assert saved.condition_dim == layout.condition_dim
    model, _ = load_model(tmp_path / "run")
    x = torch.randn(3, 20, 2, generator=torch.Generator().manual_seed(0))
    cond = torch.zeros(3, saved.condition_dim)
    t = torch.tensor([1, 5, 9]) if family == "diffusion" else torch.tensor([0.1, 0.5, 0.9])
    with torch.no_grad():
        out = model(x, t, cond)
        other = model(x, t, cond + 1.0)
    assert out.shape == (3, 20, 2) and torch.isfinite(out).all()
    assert not torch.allclose(out, other)  # the condition reaches the network (FiLM)
    assert all(torch.isfinite(p).all() for p in model.parameters())


def test_nav_windows_refuse_inpainting_presets(tmp_path_factory, project_data: Path, tmp_path: Path) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    with pytest.raises(ConfigError, match="inpaint false"):
        train_model(windows, tmp_path / "d", resolve_preset("nav-h20", TINY_NAV), seed=0, family="diffusion")
    with pytest.raises(ConfigError, match="film_condition"):
        config = resolve_preset("cfm-nav-h20", [*TINY_BASELINE, "flow.film_condition=false"])
        train_model(windows, tmp_path / "c", config, seed=0, family="cfm")
