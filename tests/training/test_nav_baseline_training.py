"""The diffusion (CoBL) and CFM families train on navigation windows, FiLM-conditioned on the nav condition."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch
from nav_helpers import TINY_NAV, small_windows

from imlectl.config import resolve_preset
from imlectl.errors import ConfigError
from imlectl.families import family_config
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


@pytest.mark.parametrize("family", ["diffusion", "cfm"])
@pytest.mark.parametrize("horizon", [40, 80])
def test_longer_baseline_presets_are_h20_with_the_imle_network_of_their_horizon(family: str, horizon: int) -> None:
    """`--model diffusion|cfm --preset nav-h40|nav-h80`: the H 20 baseline's sampler and training, on the channel
    multipliers and horizon of the IMLE preset (the paper's navigation table: "same")."""
    longer, h20 = family_config(family, f"nav-h{horizon}"), family_config(family, "nav-h20")
    imle = resolve_preset(f"nav-h{horizon}")
    assert (longer.task, longer.model.dim_mults) == (imle.task, imle.model.dim_mults)
    assert dataclasses.replace(longer.model, dim_mults=h20.model.dim_mults) == h20.model
    assert dataclasses.replace(longer, task=h20.task, model=h20.model) == h20


def test_nav_windows_refuse_inpainting_presets(tmp_path_factory, project_data: Path, tmp_path: Path) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    with pytest.raises(ConfigError, match="inpaint false"):
        train_model(windows, tmp_path / "d", resolve_preset("nav-h20", TINY_NAV), seed=0, family="diffusion")
    with pytest.raises(ConfigError, match="film_condition"):
        config = resolve_preset("cfm-nav-h20", [*TINY_BASELINE, "flow.film_condition=false"])
        train_model(windows, tmp_path / "c", config, seed=0, family="cfm")
