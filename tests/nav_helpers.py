"""Shared builders for the navigation tests: a small eth-ucy-windows artifact and a tiny nav-h20 run.

Built once per pytest session under its base temp folder (imported by the tests as `nav_helpers`; tests/
is on sys.path because tests/conftest.py lives there). Small settings as in tests/datasets/test_eth_ucy_cli.py:
train on eth, evaluate on 10 zara1 windows, one augmented copy, 6 neighbour slots.
"""

from __future__ import annotations

from pathlib import Path

import pytest

# A small network so that the run trains in seconds; the architecture code path is the preset's.
TINY_NAV = [
    "model.base_dim=8",
    "model.cond_dim=16",
    "model.groups=4",
    "imle.select_size=16",
    "imle.inner_steps=5",
    "train.batch_size=8",
    "train.steps=20",
    "train.log_every=5",
    "train.checkpoint_every=10",
    "train.warmup_steps=5",
    "train.lr=3e-3",
]


def small_windows(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> Path:
    """The small H 20 / dt 0.4 windows artifact (about 6 s to build the first time)."""
    from imlectl.datasets.eth_ucy.config import build_config
    from imlectl.datasets.eth_ucy.prepare import prepare_eth_ucy

    out = tmp_path_factory.getbasetemp() / "nav-small" / "windows"
    if not (out / "manifest.json").exists():
        config = build_config(
            "nav-h20", train_scenes=("eth",), test_scenes=("zara1",), eval_scenes=10, augment=1, max_neighbours=6
        )
        prepare_eth_ucy(project_data / "eth_ucy", out, config, seed=0, preset="nav-h20")
    return out


def tiny_nav_run(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> Path:
    """A nav-h20 run of 20 steps on `small_windows` with a tiny network."""
    from imlectl.config import resolve_preset
    from imlectl.training.run import train_model

    windows = small_windows(tmp_path_factory, project_data)
    out = windows.parent / "run"
    if not (out / "manifest.json").exists():
        train_model(windows, out, resolve_preset("nav-h20", TINY_NAV), seed=0)
    return out
