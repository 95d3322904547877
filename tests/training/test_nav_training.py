"""Navigation training data and a tiny nav-h20 run on a small eth-ucy-windows artifact from data/eth_ucy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from nav_helpers import small_windows, tiny_nav_run

from imlectl.artifacts import read_arrays
from imlectl.config import resolve_preset
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.models.nav_condition import NavLayout, nav_condition
from imlectl.models.registry import load_model
from imlectl.training.nav_data import load_nav_tensors
from imlectl.training.run import train_model


def test_condition_layout_is_ego_centric_and_sorted() -> None:
    layout = NavLayout(horizon=20, dt_s=0.4, max_neighbours=2, history=2)
    ego = np.array([[1.0, 1.0, 0.5, 0.0]], np.float32)
    goal = np.array([[5.0, 1.0]], np.float32)
    neighbours = np.array([[[9.0, 1.0, 0.0, 0.0], [2.0, 1.0, -1.0, 0.0], [1.5, 1.0, 0.0, 0.0]]], np.float32)
    mask = np.array([[True, True, False]])
    history = np.array([[[0.0, 1.0, 0, 0], [0.5, 1.0, 0, 0], [0.8, 1.0, 0, 0], [1.0, 1.0, 0.5, 0.0]]], np.float32)
    cond = nav_condition(layout, ego, goal, neighbours, mask, history)
    assert cond.shape == (1, layout.condition_dim) == (1, 4 + 10 + 4)
    np.testing.assert_allclose(cond[0, :4], [0.5, 0.0, 4.0, 0.0])
    # the nearest present neighbour first (x = 2), then x = 9; the absent one at 1.5 is skipped
    np.testing.assert_allclose(cond[0, 4:9], [1.0, 0.0, -1.5, 0.0, 1.0])
    np.testing.assert_allclose(cond[0, 9:14], [8.0, 0.0, -0.5, 0.0, 1.0])
    np.testing.assert_allclose(cond[0, 14:], [-0.5, 0.0, -0.2, 0.0])  # the 2 past positions, oldest first
    one = NavLayout(horizon=20, dt_s=0.4, max_neighbours=4, history=0)
    padded = nav_condition(one, ego, goal, neighbours[:, :1], mask[:, :1])
    np.testing.assert_array_equal(padded[0, 9:], 0.0)  # absent slots: zeros and present = 0


def test_tensors_from_the_train_split(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    data = load_nav_tensors(windows, 20)
    arrays = read_arrays(windows / "windows.hdf5")
    train = len(data)
    assert data.trajectories.shape == (train, 20, 2) and data.conditions.shape == (train, data.layout.condition_dim)
    assert data.trajectories.abs().max() <= 1.0 + 1e-5 and data.conditions.abs().max() <= 1.0 + 1e-5
    # controls integrate to the future positions from the ego-centric origin
    controls = data.normalizer.unnormalize(data.trajectories[:5]).numpy()
    state = arrays["ego/state"][:5]
    np.testing.assert_allclose(
        state[:, None, :2] + 0.4 * controls.cumsum(1), arrays["ego/future_positions"][:5], atol=1e-3
    )
    traj, cond, weights = data.batch(torch.tensor([0, 3]))
    assert traj.shape == (2, 20, 2) and cond.shape[0] == 2 and torch.equal(weights, torch.ones(2))
    with pytest.raises(ConfigError, match="horizon 20"):
        load_nav_tensors(windows, 40)


def test_tiny_run_records_what_the_planner_needs(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> None:
    run = tiny_nav_run(tmp_path_factory, project_data)
    info = read_checkpoint_info(run)
    assert info.env == "eth-ucy" and info.step == 20 and info.transition_dim == 2
    layout = info.navigation.layout
    assert (layout.horizon, layout.dt_s) == (20, 0.4) and info.condition_dim == layout.condition_dim
    assert len(info.navigation.condition_normalizer.low) == info.condition_dim
    model, _ = load_model(run)
    out = model.generate(torch.zeros(2, info.condition_dim), 3, torch.Generator().manual_seed(0))
    assert out.shape == (2, 3, 20, 2)
    windows = small_windows(tmp_path_factory, project_data)
    with pytest.raises(ConfigError, match="horizon"):
        train_model(windows, run.parent / "h40", resolve_preset("nav-h40"), seed=0)
    with pytest.raises(ConfigError, match="imle family only"):
        train_model(windows, run.parent / "diffusion", resolve_preset("nav-h20"), seed=0, family="diffusion")
