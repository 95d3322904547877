from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import tiny_config
from safetensors.torch import load_file

from imlectl.artifacts import file_sha256, read_manifest
from imlectl.errors import ArtifactError, ConfigError
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.models.frozen import cpp_compiler
from imlectl.training.loop import learning_rate
from imlectl.training.run import train_model


def _weights(run: Path) -> dict:
    return load_file(run / "model.safetensors")


def test_training_writes_a_checkpoint_and_lowers_the_loss(tiny_run: Path) -> None:
    assert read_manifest(tiny_run, "checkpoint").config["step"] == 20
    info = read_checkpoint_info(tiny_run)
    assert (info.observation_dim, info.transition_dim, info.condition_dim) == (4, 6, 8)
    log = pq.read_table(tiny_run / "train_log.parquet").to_pydict()
    assert log["step"] == [5.0, 10.0, 15.0, 20.0]
    assert log["loss"][-1] < log["loss"][0]


def test_same_seed_same_checkpoint(tiny_run: Path, umaze_windows: Path, tmp_path: Path) -> None:
    train_model(umaze_windows, tmp_path / "again", tiny_config(), seed=0)
    for name in ("model.safetensors", "ema.safetensors", "optimizer.safetensors"):
        assert file_sha256(tmp_path / "again" / name) == file_sha256(tiny_run / name)


def test_resume_continues_exactly(tiny_run: Path, umaze_windows: Path, tmp_path: Path) -> None:
    run = tmp_path / "interrupted"
    train_model(umaze_windows, run, tiny_config("train.steps=10"), seed=0)  # as if killed after step 10
    train_model(umaze_windows, run, tiny_config(), seed=0, resume=True)
    resumed, straight = _weights(run), _weights(tiny_run)
    assert all((resumed[k] == straight[k]).all() for k in straight)
    log = pq.read_table(run / "train_log.parquet").to_pydict()
    assert log["step"] == [5.0, 10.0, 15.0, 20.0]


def test_resume_recovers_a_run_killed_between_its_two_renames(
    tiny_run: Path, umaze_windows: Path, tmp_path: Path
) -> None:
    run = tmp_path / "interrupted"
    train_model(umaze_windows, run, tiny_config("train.steps=10"), seed=0)
    run.rename(tmp_path / ".interrupted.previous")  # killed after moving the step-10 run aside
    first_steps = []
    train_model(umaze_windows, run, tiny_config(), seed=0, resume=True, on_start=first_steps.append)
    assert first_steps == [10]
    resumed, straight = _weights(run), _weights(tiny_run)
    assert all((resumed[k] == straight[k]).all() for k in straight)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["interrupted"]


def test_resume_refuses_a_changed_architecture_or_seed(tiny_run: Path, umaze_windows: Path) -> None:
    with pytest.raises(ConfigError, match="saved model config differs"):
        train_model(umaze_windows, tiny_run, tiny_config("train.steps=30", "model.base_dim=16"), seed=0, resume=True)
    with pytest.raises(ConfigError, match="`seed` 0, not 1"):
        train_model(umaze_windows, tiny_run, tiny_config("train.steps=30"), seed=1, resume=True)
    with pytest.raises(ConfigError, match="already at step 20"):
        train_model(umaze_windows, tiny_run, tiny_config(), seed=0, resume=True)


def test_existing_run_is_not_overwritten_without_resume(tiny_run: Path, umaze_windows: Path) -> None:
    before = file_sha256(tiny_run)
    with pytest.raises(ArtifactError, match="already holds a run; pass `resume`"):
        train_model(umaze_windows, tiny_run, tiny_config(), seed=0)
    assert file_sha256(tiny_run) == before


def test_horizon_mismatch_with_the_data_is_refused(umaze_windows: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="windows have horizon 32, preset maze2d-umaze needs 64"):
        train_model(umaze_windows, tmp_path / "r", tiny_config("task.horizon=64"), seed=0)


def test_learning_rate_warms_up_linearly() -> None:
    config = tiny_config().train
    assert learning_rate(0, config) == pytest.approx(config.lr / 5)
    assert learning_rate(4, config) == pytest.approx(config.lr)
    assert learning_rate(100, config) == config.lr


@pytest.mark.slow
@pytest.mark.skipif(cpp_compiler() is None, reason="torch.compile on CPU needs a C++ compiler")
def test_channels_last_compiled_training_matches_the_plain_run(
    tiny_run: Path, umaze_windows: Path, tmp_path: Path
) -> None:
    run = tmp_path / "fast"
    train_model(umaze_windows, run, tiny_config("train.layout=channels-last", "train.compile=true"), seed=0)
    fast, plain = _weights(run), _weights(tiny_run)
    assert fast.keys() == plain.keys()  # nn.Module.compile keeps the parameter names: the same checkpoint format
    assert all(fast[k].shape == plain[k].shape for k in plain)
    fast_loss = pq.read_table(run / "train_log.parquet").column("loss").to_pylist()
    plain_loss = pq.read_table(tiny_run / "train_log.parquet").column("loss").to_pylist()
    assert fast_loss == pytest.approx(plain_loss, rel=1e-3)  # same function, same latents: rounding differs only


def test_compile_without_a_compiler_is_one_clear_error(
    umaze_windows: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CXX", "")
    monkeypatch.setenv("PATH", str(tmp_path))  # no g++ or clang++ on it
    with pytest.raises(ConfigError, match="train.compile needs a C\\+\\+ compiler"):
        train_model(umaze_windows, tmp_path / "r", tiny_config("train.compile=true"), seed=0)
    assert not (tmp_path / "r").exists()
