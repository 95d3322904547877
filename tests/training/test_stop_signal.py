"""SIGTERM / SIGINT stop `imlectl train` at its next resumable step with a checkpoint; --resume continues exactly."""

import signal
from pathlib import Path

import pytest
from conftest import TINY, resume_beside_straight, stop_at_first_checkpoint, train_command
from safetensors.torch import load_file

from imlectl.config import resolve_preset
from imlectl.models.checkpoint import read_checkpoint_info
from imlectl.training.run import resumable_step_multiple


def test_the_resumable_step_multiple_ends_on_a_selection_boundary() -> None:
    assert resumable_step_multiple(resolve_preset("maze2d-umaze", ["imle.inner_steps=10", "train.accumulate=2"])) == 5
    assert resumable_step_multiple(resolve_preset("maze2d-umaze", ["imle.inner_steps=1", "train.accumulate=2"])) == 1
    assert resumable_step_multiple(resolve_preset("maze2d-umaze", ["imle.inner_steps=4", "train.accumulate=1"])) == 4


@pytest.mark.slow  # training processes killed and resumed
def test_sigterm_saves_a_checkpoint_that_resumes_exactly(umaze_windows: Path, tmp_path: Path) -> None:
    sets = [*TINY, "train.steps=100000", "train.checkpoint_every=5", "imle.inner_steps=1", "train.log_every=1"]
    out = tmp_path / "run"
    code, stderr = stop_at_first_checkpoint(train_command(umaze_windows, out, sets), out)  # at step 5 or later
    assert code == 128 + signal.SIGTERM, stderr
    assert "stopped by SIGTERM at step" in stderr and "--resume continues" in stderr
    stopped_at = read_checkpoint_info(out).step
    assert 5 <= stopped_at < 100_000
    # the stopped run, resumed to a step beyond, equals a run that went there without a stop
    resume_beside_straight(umaze_windows, out, sets, tmp_path / "straight")
    resumed, straight = load_file(out / "model.safetensors"), load_file(tmp_path / "straight" / "model.safetensors")
    assert all((resumed[k] == straight[k]).all() for k in straight)
