from pathlib import Path

import pytest
from conftest import tiny_config

from imlectl.cli import main
from imlectl.errors import ArtifactError
from imlectl.reports.markdown import write_report
from imlectl.reports.training import training_table
from imlectl.training.run import train_model


@pytest.mark.bf16
def test_report_compares_training_runs_in_a_table_and_a_loss_plot(
    tiny_run: Path, umaze_windows: Path, tmp_path: Path
) -> None:
    bf16 = tmp_path / "bf16-run"
    train_model(umaze_windows, bf16, tiny_config("train.precision=bf16", "train.layout=channels-last"), seed=0)
    with pytest.raises(SystemExit) as exit_info:
        main(["report", "--in", str(tiny_run), "--in", str(bf16), "--out", str(tmp_path / "report")])
    assert exit_info.value.code in (0, None)
    text = (tmp_path / "report" / "report.md").read_text()
    assert "## Training" in text and "![training loss](training_loss.png)" in text
    rows = [line for line in text.splitlines() if line.startswith("| run") or "| imle |" in line]
    assert len(rows) == 3  # header, then one row per run in input order
    assert "fp32 · channels-first" in rows[1] and "bf16 · channels-last" in rows[2] and "| 20 |" in rows[2]
    assert (tmp_path / "report" / "training_loss.png").stat().st_size > 0


def test_a_run_without_a_log_is_one_clear_error(umaze_windows: Path, tmp_path: Path) -> None:
    bare = tmp_path / "bare"  # killed after its checkpoint at step 10, before the first log row at step 50
    done = []

    def kill_after_step_ten(steps: int) -> None:
        done.append(steps)
        if len(done) > 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        config = tiny_config("train.steps=100", "train.log_every=50")
        train_model(umaze_windows, bare, config, seed=0, progress=kill_after_step_ten)
    with pytest.raises(ArtifactError, match="bare: a checkpoint without train_log.parquet"):
        training_table([bare])
    with pytest.raises(ArtifactError, match="train_log.parquet"):
        write_report([bare], tmp_path / "r")
    assert not (tmp_path / "r").exists()  # nothing half-written
