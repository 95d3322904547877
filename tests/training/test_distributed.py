"""Data-parallel training (imlectl/training/distributed.py): N gloo ranks follow the 1-rank run with the same global
batch, and a run resumes on another world size."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from conftest import TINY, resume_beside_straight, stop_at_first_checkpoint, train_command
from safetensors.torch import load_file

from imlectl.config import resolve_preset
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError
from imlectl.models.checkpoint import CheckpointInfo, read_checkpoint_info
from imlectl.models.registry import build_model
from imlectl.training.data import WindowTensors
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.families import build_objective

SMALL_VALUE = ["value.base_dim=8", "value.dim_mults=[1, 2]"]
FAMILY_PRESETS = {  # case: (family, preset, overrides)
    "imle": ("imle", "maze2d-umaze", []),
    "adaptive imle": ("imle", "maze2d-umaze", ["imle.adaptive=true", "imle.inner_steps=1"]),
    "diffusion": ("diffusion", "diffuser-maze2d-umaze", ["diffusion.num_train_steps=16"]),
    "cfm": ("cfm", "cfm-maze2d-umaze", []),
    "value": ("value", "diffuser-loco-hopper", ["diffusion.num_train_steps=16", *SMALL_VALUE]),
}
WEIGHT_FILES = ("model", "ema")


def _windows(conditioning: str) -> WindowTensors:
    """Random windows with returns: the objectives' arithmetic does not care what the rows mean."""
    rows = torch.randn(400, 6, generator=torch.Generator().manual_seed(1))
    starts = torch.arange(0, 400 - 32, 4)
    returns = torch.randn(len(starts), generator=torch.Generator().manual_seed(2))
    return WindowTensors(rows, starts, None, 32, 4, conditioning, returns)


def _gradients(case: str, shard: Shard) -> list[torch.Tensor]:
    """The gradients of one mini-batch of a case's objective, computed on `shard`'s share and averaged."""
    family, preset, extra = FAMILY_PRESETS[case]
    config = resolve_preset(preset, [*TINY, *extra])
    conditioning = "start" if family == "value" else "start-goal"
    unit = LimitsNormalizer(np.zeros(6, np.float32), np.ones(6, np.float32))
    cond_dim = 4 if family == "value" else 8
    torch.manual_seed(0)
    model = build_model(CheckpointInfo(config, family, "maze2d-umaze-v1", 4, 6, cond_dim, unit, 0, 0, "0" * 64))
    loss, _ = build_objective(family, model, _windows(conditioning), config, shard).loss(
        0, torch.Generator().manual_seed(3)
    )
    loss.backward()
    params = list(model.parameters())
    shard.average_gradients(params)
    return [p.grad.clone() for p in params]


def _rank(rank: int, world_size: int, store: str, out: str) -> None:
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=world_size)
    shard = Shard(rank, world_size)
    grads = {case: _gradients(case, shard) for case in FAMILY_PRESETS}
    if rank == 0:
        torch.save(grads, out)
    dist.destroy_process_group()


def test_every_familys_sharded_gradient_is_the_whole_batchs(tmp_path: Path) -> None:
    mp.spawn(_rank, args=(2, str(tmp_path / "store"), str(tmp_path / "grads.pt")), nprocs=2)
    sharded = torch.load(tmp_path / "grads.pt")
    for case in FAMILY_PRESETS:
        whole = _gradients(case, SINGLE_PROCESS)
        assert all(torch.allclose(a, b, atol=1e-6, rtol=1e-4) for a, b in zip(sharded[case], whole, strict=True))
        assert any(float(g.abs().max()) > 1e-4 for g in whole), case  # a real gradient, not zeros


def test_a_mini_batch_that_does_not_split_evenly_is_refused() -> None:
    with pytest.raises(ConfigError, match="does not split evenly over 3 processes"):
        Shard(0, 3).take(torch.zeros(8))


def _max_difference(a: Path, b: Path) -> float:
    worst = 0.0
    for name in WEIGHT_FILES:
        left, right = load_file(a / f"{name}.safetensors"), load_file(b / f"{name}.safetensors")
        worst = max(worst, *(float((left[k] - right[k]).abs().max()) for k in left))
    return worst


@pytest.mark.slow  # two ranks launched through torchrun's launcher, killed with SIGTERM, resumed on one rank
def test_two_ranks_follow_one_and_stop_where_one_rank_resumes(umaze_windows: Path, tmp_path: Path) -> None:
    """The 2-rank steps, then 3 on one rank, give the weights and EMA of a straight 1-rank run: so the 2 ranks
    followed the 1-rank run, and their saved state does not depend on the world size."""
    sets = [*TINY, "train.steps=100000", "train.checkpoint_every=5", "imle.inner_steps=1"]
    out = tmp_path / "run"
    code, stderr = stop_at_first_checkpoint(train_command(umaze_windows, out, sets, "--nproc", "2"), out)
    assert code == 128 + signal.SIGTERM, stderr
    assert stderr.count("stopped by SIGTERM at step") == 1, stderr  # rank 0 speaks for both
    stopped_at = read_checkpoint_info(out).step
    assert 5 <= stopped_at < 100_000
    resume_beside_straight(umaze_windows, out, sets, tmp_path / "straight")  # on one rank
    assert _max_difference(out, tmp_path / "straight") < 1e-6
