"""Adaptive IMLE (`imle.adaptive`, the paper's code's ada_imle): per-window latents and thresholds."""

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from conftest import tiny_config
from safetensors.torch import load_file

from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.datasets.windows import load_windows
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import OBJECTIVE_STATE_FILE, CheckpointInfo
from imlectl.models.registry import build_model
from imlectl.training.data import WindowTensors
from imlectl.training.families import build_objective
from imlectl.training.run import train_model

ADAPTIVE = ["imle.adaptive=true", "imle.inner_steps=1", "train.checkpoint_every=5"]


def _objective(umaze_windows: Path):  # noqa: ANN202 - the CIMLEObjective under test
    config = tiny_config(*ADAPTIVE)
    data = WindowTensors.from_windows(load_windows(umaze_windows))
    unit = LimitsNormalizer(np.zeros(6, np.float32), np.ones(6, np.float32))
    torch.manual_seed(0)
    model = build_model(CheckpointInfo(config, "imle", "maze2d-umaze-v1", 4, 6, 8, unit, 0, 0, "0" * 64))
    return build_objective("imle", model, data, config)


def test_the_first_visit_renews_a_window_and_sets_its_threshold(umaze_windows: Path) -> None:
    objective = _objective(umaze_windows)
    generator = torch.Generator().manual_seed(0)
    _, metrics = objective.loss(0, generator)
    assert metrics["renewed"] == 1.0  # thresholds start at infinity
    thresholds = objective.state_dict()["thresholds"]
    visited = torch.isfinite(thresholds)
    assert 0 < int(visited.sum()) <= 8 and bool((thresholds[visited] > 0).all())
    assert int(torch.isinf(thresholds).sum()) == len(thresholds) - int(visited.sum())


def test_a_window_farther_than_its_threshold_keeps_its_latent(umaze_windows: Path) -> None:
    objective = _objective(umaze_windows)
    objective.loss(0, torch.Generator().manual_seed(0))
    state = objective.state_dict()
    state["thresholds"].zero_()  # no window is within 0 of its output: none is renewed
    before = state["latents"].clone()
    _, metrics = objective.loss(1, torch.Generator().manual_seed(1))
    assert metrics["renewed"] == 0.0
    assert torch.equal(objective.state_dict()["latents"], before)
    assert bool((objective.state_dict()["thresholds"] >= 0).all())


def test_an_adaptive_run_saves_its_windows_state_and_resumes_exactly(umaze_windows: Path, tmp_path: Path) -> None:
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    train_model(umaze_windows, straight, tiny_config(*ADAPTIVE, "train.steps=10"), seed=0)
    train_model(umaze_windows, resumed, tiny_config(*ADAPTIVE, "train.steps=5"), seed=0)
    train_model(umaze_windows, resumed, tiny_config(*ADAPTIVE, "train.steps=10"), seed=0, resume=True)
    for name in ("model.safetensors", OBJECTIVE_STATE_FILE):
        a, b = load_file(straight / name), load_file(resumed / name)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name
    renewed = pq.read_table(straight / "train_log.parquet").column("renewed").to_pylist()
    assert renewed and all(0.0 <= share <= 1.0 for share in renewed)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["imle.adaptive=true", "imle.inner_steps=5"], "imle.adaptive selects for every mini-batch"),
        (["imle.adaptive_threshold=0"], "imle.adaptive_threshold must be in \\(0, 1\\]"),
        (["imle.adaptive_threshold=1.5"], "imle.adaptive_threshold must be in \\(0, 1\\]"),
    ],
)
def test_bad_adaptive_settings_are_one_line(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        tiny_config(*overrides)
