"""`imlectl bench --train`'s library (imlectl/training/bench.py): steps/s through the real training loop."""

from pathlib import Path

import pytest

from imlectl.cpu_features import auto_precision
from imlectl.errors import ConfigError
from imlectl.training.bench import bench_training


@pytest.mark.slow  # the full preset's network
def test_training_bench_times_the_real_loop() -> None:
    [result] = bench_training("maze2d-umaze", "imle", ["fp32"], steps=2, warmup=1, seed=0)
    assert result["steps"] == 2 and result["steps_per_s"] > 0
    with pytest.raises(ConfigError, match="unknown key"):
        bench_training("maze2d-umaze", "imle", ["fp32"], steps=1, warmup=0, seed=0, overrides=["imle.nope=1"])


@pytest.mark.slow  # the full preset's network
def test_training_bench_reports_what_auto_resolved_to() -> None:
    [result] = bench_training("maze2d-umaze", "imle", ["auto"], steps=1, warmup=0, seed=0)
    assert result["precision"] == auto_precision()


def test_training_bench_on_given_windows(tmp_path_factory, project_data: Path, umaze_windows: Path) -> None:
    from nav_helpers import small_windows

    tiny = ["model.base_dim=8", "model.cond_dim=16", "model.groups=4", "imle.select_size=8", "train.batch_size=4"]
    [nav] = bench_training(
        "nav-h20", "imle", ["fp32"], steps=2, warmup=1, seed=0, overrides=tiny,
        data=small_windows(tmp_path_factory, project_data),
    )  # fmt: skip
    assert nav["preset"] == "nav-h20" and nav["steps"] == 2 and nav["steps_per_s"] > 0
    with pytest.raises(ConfigError, match="horizon 32, preset maze2d-umaze needs 128"):
        bench_training("maze2d-umaze", "imle", ["fp32"], steps=1, warmup=0, seed=0, data=umaze_windows)
