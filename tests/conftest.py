"""Shared fixtures: a small generated Maze2D dataset and a briefly trained tiny run, built once per session."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from imlectl.config import RunConfig, resolve_preset

# The test models are small, and two OpenMP threads on two cores slow to a crawl when anything else runs.
torch.set_num_threads(1)
# pytest-xdist's workers inherit COLUMNS=80, which rich's consoles would keep as their width from import on; the
# CLI tests that read wide tables set COLUMNS per invocation.
os.environ.pop("COLUMNS", None)

# A small network so that tests train in seconds; the architecture code path is the preset's.
TINY = [
    "model.base_dim=8",
    "model.cond_dim=16",
    "model.dim_mults=[1, 2]",
    "model.groups=4",
    "task.horizon=32",
    "imle.select_size=16",
    "imle.inner_steps=5",
    "train.batch_size=8",
    "train.steps=20",
    "train.log_every=5",
    "train.checkpoint_every=10",
    "train.warmup_steps=5",
    "train.lr=3e-3",
]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Tests marked bf16 count as slow on a CPU without bfloat16 kernels (AVX2 only), where bf16 is ~11x fp32.
    The modules with slow tests run first: under pytest-xdist's `--dist loadfile --no-loadscope-reorder`
    (pipelines/test.sh) they are the first modules handed out, one per free worker, so the long ones do not queue
    on one core or start last."""
    from imlectl.cpu_features import has_bf16_kernels

    if not has_bf16_kernels():
        for item in items:
            if item.get_closest_marker("bf16") is not None:
                item.add_marker(pytest.mark.slow)
    slow_modules = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow_modules)  # whole modules (their fixtures), order kept


@pytest.fixture(autouse=True)
def _eager_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    """`eval`, `bench` and `serve` without --graph run the default rule of imlectl/models/fastest.py, which
    compiles the network (20-80 s a shape) where a C++ compiler is found: tests not about the graph run it
    eagerly, the rule seeing no compiler. Tests of the compiled graph ask for it (`--graph compiled`); tests of
    the rule set the compiler it sees themselves."""
    from imlectl.models import fastest

    monkeypatch.setattr(fastest, "cpp_compiler", lambda: None)


@pytest.fixture
def without_onnxruntime(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make `import onnxruntime` (and its quantization package) fail as where the deploy extra is missing."""
    for module in ("onnxruntime", "onnxruntime.quantization"):
        monkeypatch.setitem(sys.modules, module, None)


@pytest.fixture(scope="session", autouse=True)
def _hash_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Keep the sha256 cache of artifact reads (imlectl/artifacts/hash_cache.py) out of the user's cache folder."""
    os.environ["IMLECTL_CACHE_DIR"] = str(tmp_path_factory.mktemp("hash-cache"))


def train_command(data: Path, out: Path, sets: list[str], *extra: str) -> list[str]:
    """`python -m imlectl train` of the maze2d-umaze preset with `--set` SETS, one thread, and EXTRA options."""
    command = [sys.executable, "-m", "imlectl", "train", "--preset", "maze2d-umaze", "--data", str(data)]
    return [*command, "--out", str(out), "--threads", "1", *[a for s in sets for a in ("--set", s)], *extra]


def resume_beside_straight(data: Path, out: Path, sets: list[str], straight: Path) -> None:
    """Resume the stopped run in `out` for 3 steps past its checkpoint, and train `straight` there without a stop."""
    from imlectl.models.checkpoint import read_checkpoint_info
    from imlectl.training.run import train_model

    config = resolve_preset("maze2d-umaze", [*sets, f"train.steps={read_checkpoint_info(out).step + 3}"])
    train_model(data, out, config, seed=0, resume=True)
    train_model(data, straight, config, seed=0)


def stop_at_first_checkpoint(command: list[str], out: Path, timeout_s: float = 180) -> tuple[int, str]:
    """Start `imlectl train` COMMAND, send it SIGTERM once `out` holds its first checkpoint; (exit code, stderr)."""
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, env=os.environ | {"COLUMNS": "200"})
    deadline = time.monotonic() + timeout_s
    while not (out / "manifest.json").exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    return process.returncode, stderr


def tiny_config(*extra: str) -> RunConfig:
    return resolve_preset("maze2d-umaze", [*TINY, *extra])


@pytest.fixture(scope="session")
def umaze_raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from imlectl.datasets.maze2d.generate import write_maze2d_dataset

    return write_maze2d_dataset(tmp_path_factory.mktemp("data") / "raw", "umaze", 5000, seed=0)


@pytest.fixture(scope="session")
def umaze_windows(umaze_raw: Path) -> Path:
    from imlectl.datasets.windows import prepare_d4rl_windows

    return prepare_d4rl_windows(umaze_raw, umaze_raw.parent / "windows", horizon=32, stride=4)


@pytest.fixture(scope="session")
def tiny_run(umaze_windows: Path) -> Path:
    from imlectl.training.run import train_model

    out = umaze_windows.parent / "run"
    train_model(umaze_windows, out, tiny_config(), seed=0)
    return out


@pytest.fixture(scope="session")
def project_data() -> Path:
    """The repository's data/ folder (ETH/UCY files, behaviour policies, sources.toml); IMLECTL_DATA overrides it."""
    from imlectl.datasets.sources import data_dir

    return data_dir()


def refused(capsys: pytest.CaptureFixture, expected: str, *args: str) -> None:
    """`imlectl ARGS` exits 2 with one red line, containing `expected`, and no traceback."""
    from imlectl.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exit_info.value.code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: ") and expected in lines[0], lines[0]
