"""End to end through the CLI on the real ETH/UCY files: download --from -> prepare -> weights -> inspect,
the same seed giving the same bytes, and one clear error line for each kind of bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from imlectl.artifacts import file_sha256, read_manifest, read_table
from imlectl.cli import app, main

SMALL = ["--train", "eth", "--test", "zara1", "--eval-scenes", "10", "--augment", "1", "--max-neighbours", "6"]


@pytest.fixture(scope="module")
def eth_ucy(project_data: Path) -> Path:
    return project_data / "eth_ucy"


@pytest.fixture(scope="module")
def raw(eth_ucy: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("eth_ucy") / "raw"
    result = CliRunner().invoke(app, ["data", "download", "eth-ucy", "--out", str(out)])  # from data/eth_ucy
    assert result.exit_code == 0, result.output
    assert read_manifest(out, "raw-eth-ucy").config["origin"] == str(eth_ucy)
    return out


def _prepare(raw: Path, out: Path, *extra: str) -> None:
    args = ["data", "prepare", "eth-ucy", "--raw", str(raw), "--out", str(out), "--horizon", "20", "--dt", "0.4"]
    result = CliRunner().invoke(app, [*args, *SMALL, *extra])
    assert result.exit_code == 0, result.output


def _fail(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "Traceback" not in err
    return err


def test_download_prepare_weights_inspect(raw: Path, tmp_path: Path) -> None:
    assert read_manifest(raw, "raw-eth-ucy").config["sha256"]["biwi_eth.txt"].startswith("cf8d3fd3")
    first, second = tmp_path / "w1", tmp_path / "w2"
    _prepare(raw, first, "--seed", "3")
    _prepare(raw, second, "--seed", "3")
    files = sorted(p.name for p in first.iterdir())
    assert files == ["index.parquet", "manifest.json", "windows.hdf5"]
    assert {f: file_sha256(first / f) for f in files} == {f: file_sha256(second / f) for f in files}

    manifest = read_manifest(first, "eth-ucy-windows")
    index = read_table(first / "index.parquet").to_pandas()
    assert manifest.config["num_train"] == 2 * manifest.config["num_train_original"] == (index.split == "train").sum()
    test = index[index.split == "test"]
    assert len(test) == 10 and test.eval_set.all() and set(test.scene) == {"crowds_zara01"}
    train = index[index.split == "train"]
    assert set(train.scene) == {"biwi_eth"} and (train.augmented == (train.copy_id == 1)).all()
    assert (train.transforms[train.augmented].str.startswith("rotate+translate")).all()
    assert (index.safety_return <= 0).all()

    weights = tmp_path / "weights"
    result = CliRunner().invoke(app, ["weights", "--in", str(first), "--scheme", "exp", "--out", str(weights)])
    assert result.exit_code == 0, result.output
    table = read_table(weights / "weights.parquet").to_pandas()
    np.testing.assert_array_equal(table.window_id, train.window_id)
    assert table.weight.between(0.1, 3.0).all()
    median = np.median(table["return"])
    assert np.allclose(table.weight[table["return"] == median], 1.0)
    assert (weights / "histogram.png").stat().st_size > 1000

    shown = CliRunner().invoke(app, ["data", "inspect", str(first)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    for text in ("eth-ucy-windows", "windows per scene", "biwi_eth", "clear at 1 m", "train, augmented", "labels"):
        assert text in shown.output
    shown = CliRunner().invoke(app, ["data", "inspect", str(weights)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0 and "weight distribution" in shown.output


def test_missing_and_corrupt_raw_files(eth_ucy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    partial = tmp_path / "partial"
    shutil.copytree(eth_ucy, partial)
    (partial / "students003.txt").unlink()
    err = _fail(capsys, ["data", "download", "eth-ucy", "--from", str(partial), "--out", str(tmp_path / "a")])
    assert "missing raw file(s) students003.txt" in err
    corrupt = tmp_path / "corrupt"
    shutil.copytree(eth_ucy, corrupt)
    with open(corrupt / "biwi_hotel.txt", "a") as handle:
        handle.write("0\t1.0\t0.0\t0.0\n")
    err = _fail(capsys, ["data", "download", "eth-ucy", "--from", str(corrupt), "--out", str(tmp_path / "b")])
    assert "sha256 mismatch" in err and "biwi_hotel.txt" in err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    both = ["data", "download", "eth-ucy", "--online", "--from", str(eth_ucy), "--out", str(tmp_path / "c")]
    assert "--online and --from exclude each other" in _fail(capsys, both)


def test_bad_prepare_input(raw: Path, eth_ucy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["data", "prepare", "eth-ucy", "--out", str(tmp_path / "w")]
    err = _fail(capsys, [*base, "--raw", str(raw), "--horizon", "500"])
    assert "--horizon 500" in err and "longest train track" in err
    err = _fail(capsys, [*base, "--raw", str(raw), "--train", "eth,atlantis"])
    assert "unknown scene(s) atlantis" in err
    broken = tmp_path / "broken"
    shutil.copytree(eth_ucy, broken)
    with open(broken / "crowds_zara01.txt", "a") as handle:
        handle.write("3000\t7.0\tnorth\t2.5\n")
    err = _fail(capsys, [*base, "--raw", str(broken)])
    assert "crowds_zara01.txt line 5154" in err and "4 tab-separated numbers" in err
    err = _fail(capsys, [*base, "--raw", str(tmp_path / "nowhere")])
    assert "no such folder" in err
    err = _fail(capsys, [*base, "--raw", str(raw), "--smooth-prob", "1.5"])
    assert "--smooth-prob must be in [0, 1]" in err
    assert not (tmp_path / "w").exists()


def test_smooth_prob_sets_the_share_of_smoothed_copies(raw: Path, tmp_path: Path) -> None:
    for prob, expected in ((1.0, True), (0.0, False)):
        _prepare(raw, tmp_path / str(prob), "--augment", "2", "--smooth-prob", str(prob))
        index = read_table(tmp_path / str(prob) / "index.parquet").to_pandas()
        copies = index[index.augmented]
        assert len(copies) > 0 and (copies.smoothed == expected).all()
        assert not index[~index.augmented].smoothed.any()  # originals stay as recorded
        assert read_manifest(tmp_path / str(prob)).config["smooth_prob"] == prob
