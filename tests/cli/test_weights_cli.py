"""`imlectl weights` on D4RL windows (return-to-go), and `train --weights` reading the artifact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from imlectl.artifacts import read_manifest, read_table
from imlectl.cli import app, main
from imlectl.datasets.windows import load_window_weights, load_windows


def _weights(windows: Path, out: Path, *extra: str) -> None:
    result = CliRunner().invoke(app, ["weights", "--in", str(windows), "--out", str(out), *extra])
    assert result.exit_code == 0, result.output


def test_exponential_weights_of_d4rl_windows_feed_training(umaze_windows: Path, tmp_path: Path) -> None:
    out = tmp_path / "exp"
    _weights(umaze_windows, out, "--scheme", "exp", "--beta", "0.5")
    manifest = read_manifest(out, "weights")
    assert manifest.config["return_column"] == "return_to_go" and manifest.config["clip"] == [0.1, 3.0]
    table = read_table(out / "weights.parquet").to_pandas()
    index = read_table(umaze_windows / "index.parquet").to_pandas()
    np.testing.assert_array_equal(table.window_id, index.window_id)
    np.testing.assert_allclose(table["return"], index.return_to_go)
    expected = np.exp((index.return_to_go - manifest.config["median"]) / manifest.config["scale"]).clip(0.1, 3.0)
    np.testing.assert_allclose(table.weight, expected)
    windows = load_windows(umaze_windows, out)
    assert windows.weights is not None
    np.testing.assert_allclose(windows.weights, load_window_weights(out / "weights.parquet", len(index)))


def test_d4rl_weights_are_reported_by_the_windows_step_in_its_episode(umaze_windows: Path, tmp_path: Path) -> None:
    out = tmp_path / "exp"
    _weights(umaze_windows, out, "--scheme", "exp")
    index = read_table(umaze_windows / "index.parquet").to_pandas()
    offsets = index.start - index.groupby("segment").start.transform("min")
    weights = read_table(out / "weights.parquet").column("weight").to_numpy()
    by_step = read_manifest(out, "weights").config["weight_by_episode_step"]
    assert by_step["0"] == pytest.approx(weights[offsets == 0].mean())
    assert by_step["10-49"] == pytest.approx(weights[(offsets >= 10) & (offsets < 50)].mean())
    shown = CliRunner().invoke(app, ["data", "inspect", str(out)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0 and f"0: {by_step['0']:.3g}, 1-9: {by_step['1-9']:.3g}" in shown.output


def test_linear_none_and_clip(umaze_windows: Path, tmp_path: Path) -> None:
    _weights(umaze_windows, tmp_path / "linear", "--scheme", "linear")
    linear = read_table(tmp_path / "linear" / "weights.parquet").column("weight").to_numpy()
    assert linear.min() == 0.0 and linear.max() == 1.0
    _weights(umaze_windows, tmp_path / "clipped", "--scheme", "linear", "--clip", "0.2", "0.8")
    clipped = read_table(tmp_path / "clipped" / "weights.parquet").column("weight").to_numpy()
    np.testing.assert_allclose(clipped, linear.clip(0.2, 0.8))
    _weights(umaze_windows, tmp_path / "none", "--scheme", "none")
    assert (read_table(tmp_path / "none" / "weights.parquet").column("weight").to_numpy() == 1.0).all()


def test_bad_weights_input(umaze_windows: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, message in [
        (["--in", str(umaze_windows), "--scheme", "softmax"], "--scheme must be one of exp, linear, none"),
        (["--in", str(umaze_windows.parent / "raw")], "expected an artifact of kind windows or eth-ucy-windows"),
        (["--in", str(tmp_path / "missing")], "no such artifact folder"),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            main(["weights", *argv, "--out", str(tmp_path / "w")])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err
