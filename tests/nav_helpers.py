"""Shared builders for the navigation tests: a small eth-ucy-windows artifact and a tiny nav-h20 run, and a
generator with random weights (in memory or as a run folder) for tests that need no data.

Built once per pytest session under its base temp folder (imported by the tests as `nav_helpers`; tests/
is on sys.path because tests/conftest.py lives there). Small settings as in tests/datasets/test_eth_ucy_cli.py:
train on eth, evaluate on 10 zara1 windows, one augmented copy, 6 neighbour slots.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def random_nav_generator(horizon: int = 20, dt: float = 0.4) -> tuple[Any, Any]:
    """A tiny nav-h20 generator with random weights (seed 0) and its CheckpointInfo: 4 neighbour slots, 2 past
    positions; for tests whose outcome does not depend on training."""
    import numpy as np
    import torch

    from imlectl.config import resolve_preset
    from imlectl.datasets.normalization import LimitsNormalizer
    from imlectl.models.checkpoint import CheckpointInfo, NavigationFacts
    from imlectl.models.imle import IMLEGenerator
    from imlectl.models.nav_condition import NavLayout

    tiny = ["model.base_dim=8", "model.cond_dim=16", "model.groups=4", f"task.horizon={horizon}"]
    run = resolve_preset("nav-h20", tiny)
    layout = NavLayout(horizon=horizon, dt_s=dt, max_neighbours=4, history=2)
    c = layout.condition_dim
    info = CheckpointInfo(
        run=run,
        family="imle",
        env="eth-ucy",
        observation_dim=4,
        transition_dim=2,
        condition_dim=c,
        normalizer=LimitsNormalizer(np.full(2, -2.0, np.float32), np.full(2, 2.0, np.float32)),
        step=0,
        seed=0,
        data_sha256="0" * 64,
        navigation=NavigationFacts(
            layout, LimitsNormalizer(np.full(c, -10.0, np.float32), np.full(c, 10.0, np.float32))
        ),
    )
    torch.manual_seed(0)
    return IMLEGenerator.from_info(info).eval(), info


def random_nav_run(out: Path) -> Path:
    """`random_nav_generator` saved as a checkpoint run folder at `out` (no data, no training)."""
    import torch

    from imlectl.models.checkpoint import TrainingState, save_checkpoint

    model, info = random_nav_generator()
    weights = {name: value.detach().clone() for name, value in model.state_dict().items()}
    optimizer = torch.optim.Adam(model.parameters()).state_dict()
    state = TrainingState(step=0, model=weights, ema=weights, optimizer=optimizer, rng=torch.get_rng_state(), log=[])
    save_checkpoint(out, info, state, [])
    return out


def synthetic_windows(out: Path, train: int = 64, test: int = 4) -> Path:
    """An eth-ucy-windows artifact at `out` of straight walks (seed 0): `train` train and `test` test windows of
    H 20 at dt 0.4, 2 past steps, 3 neighbour slots (the last one empty); written without trajdata, for tests
    in environments without it (the deploy extra's)."""
    import numpy as np

    from imlectl.datasets.eth_ucy.augment import identity_transforms
    from imlectl.datasets.eth_ucy.config import build_config
    from imlectl.datasets.eth_ucy.extract import Windows
    from imlectl.datasets.eth_ucy.prepare import write_windows_artifact

    horizon, past, slots, dt = 20, 2, 3, 0.4
    config = build_config("nav-h20", history=past, max_neighbours=slots, eval_scenes=test)
    rng = np.random.default_rng(0)
    n = train + test
    steps = np.arange(-past, horizon + 1) * dt  # (T,) seconds from the current step
    start, velocity = rng.uniform(-4, 4, (n, slots + 1, 1, 2)), rng.uniform(-1.2, 1.2, (n, slots + 1, 1, 2))
    states = np.concatenate(
        [start + velocity * steps[:, None], np.broadcast_to(velocity, start.shape[:2] + (len(steps), 2))], -1
    )
    states[:, -1] = 0.0  # the empty slot
    mask = np.ones((n, slots), bool)
    mask[:, -1] = False
    windows = Windows(
        ego_history=states[:, 0, : past + 1],
        ego_future=states[:, 0, past + 1 :],
        neighbour_history=states[:, 1:, : past + 1],
        neighbour_history_mask=np.repeat(mask[..., None], past + 1, -1),
        neighbour_future=states[:, 1:, past + 1 :],
        neighbour_future_mask=np.repeat(mask[..., None], horizon, -1),
        neighbour_mask=mask,
        scene_set=np.array(["eth"] * train + ["zara1"] * test),
        scene=np.array(["biwi_eth"] * train + ["crowds_zara01"] * test),
        agent_id=np.array([str(i) for i in range(n)]),
        time_step=np.arange(n, dtype=np.int64),
    )
    split = np.array(["train"] * train + ["test"] * test)
    raw = out.parent / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    record = {"dataset": "eth-ucy", "preset": "nav-h20", **config.as_dict(), "num_train": train, "num_test": test}
    write_windows_artifact(out, windows, identity_transforms(n), split, config, record, raw)
    return out
