"""Importing D4RL-format HDF5 files into raw artifacts, the catalog, and `imlectl data import d4rl`."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from imlectl.datasets.d4rl.catalog import d4rl_sources, name_for_file, resolve
from imlectl.datasets.d4rl.download import url_file_name
from imlectl.datasets.d4rl.importer import import_d4rl, infer_env
from imlectl.datasets.d4rl.schema import read_raw_artifact
from imlectl.errors import ConfigError, DataError

STEPS = 200


def _write_d4rl(path: Path, *, drop: tuple[str, ...] = (), nan: bool = False) -> Path:
    """A small Maze2D-like D4RL file: observations (N, 4), actions (N, 2), infos/*, and a metadata group."""
    rng = np.random.default_rng(0)
    observations = rng.normal(size=(STEPS, 4)).astype(np.float32)
    if nan:
        observations[17, 2] = np.nan
    arrays = {
        "observations": observations,
        "actions": rng.uniform(-1, 1, size=(STEPS, 2)).astype(np.float32),
        "rewards": (rng.uniform(size=STEPS) > 0.9).astype(np.float32),
        "terminals": np.zeros(STEPS, dtype=bool),
        "timeouts": np.arange(STEPS) % 50 == 49,
        "infos/goal": np.tile(np.float32([1.0, 1.0]), (STEPS, 1)),
        "infos/qpos": observations[:, :2],
        "infos/qvel": observations[:, 2:],
    }
    with h5py.File(path, "w") as handle:
        for key, value in arrays.items():
            if key not in drop:
                handle.create_dataset(key, data=value, compression="gzip")
        handle["metadata/algorithm"] = "waypoint controller"
    return path


def test_import_writes_the_arrays_with_canonical_dtypes(tmp_path: Path) -> None:
    file = _write_d4rl(tmp_path / "maze2d-umaze-sparse-v1.hdf5")
    out = import_d4rl(file, tmp_path / "raw")
    manifest, arrays = read_raw_artifact(out)
    assert arrays["observations"].shape == (STEPS, 4) and arrays["observations"].dtype == np.float32
    assert arrays["actions"].shape == (STEPS, 2) and arrays["actions"].dtype == np.float32
    assert arrays["rewards"].shape == (STEPS,) and arrays["rewards"].dtype == np.float32
    assert arrays["terminals"].dtype == bool and arrays["timeouts"].sum() == STEPS // 50
    assert arrays["infos/goal"].shape == (STEPS, 2)
    assert not any(key.startswith("metadata") for key in arrays)
    assert manifest.stage == "data import d4rl"
    assert manifest.config["env"] == "maze2d-umaze-v1"
    assert manifest.config["source"] == str(file)
    assert manifest.inputs == [{"path": str(file), "sha256": manifest.config["sha256"]}]


def test_import_fills_missing_timeouts_with_false(tmp_path: Path) -> None:
    file = _write_d4rl(tmp_path / "old.hdf5", drop=("timeouts",))
    manifest, arrays = read_raw_artifact(import_d4rl(file, tmp_path / "raw", env="maze2d-umaze-v0"))
    assert arrays["timeouts"].shape == (STEPS,) and not arrays["timeouts"].any()
    assert manifest.config["env"] == "maze2d-umaze-v0" and manifest.config["timeouts_in_file"] is False


def test_missing_observations_names_the_file_and_key(tmp_path: Path) -> None:
    file = _write_d4rl(tmp_path / "broken.hdf5", drop=("observations",))
    with pytest.raises(DataError, match="observations") as caught:
        import_d4rl(file, tmp_path / "raw")
    assert str(file) in str(caught.value) and "\n" not in str(caught.value)
    assert not (tmp_path / "raw").exists()


def test_nan_in_observations_is_refused(tmp_path: Path) -> None:
    file = _write_d4rl(tmp_path / "nan.hdf5", nan=True)
    with pytest.raises(DataError, match="NaN") as caught:
        import_d4rl(file, tmp_path / "raw")
    assert str(file) in str(caught.value) and "row 17" in str(caught.value)


def test_a_file_that_is_not_hdf5_is_refused(tmp_path: Path) -> None:
    file = tmp_path / "data.hdf5"
    file.write_text("<html>404</html>")
    with pytest.raises(DataError, match="not an HDF5 file"):
        import_d4rl(file, tmp_path / "raw")
    with pytest.raises(DataError, match="no such file"):
        import_d4rl(tmp_path / "absent.hdf5", tmp_path / "raw")


def test_env_is_inferred_from_official_file_names() -> None:
    assert infer_env(Path("maze2d-large-sparse-v1.hdf5")) == "maze2d-large-v1"
    assert infer_env(Path("/data/hopper_medium_replay-v2.hdf5")) == "hopper-medium-replay-v2"
    assert infer_env(Path("my-maze.hdf5")) == "my-maze"


def test_catalog_resolves_official_names_and_mirrors() -> None:
    sources = d4rl_sources()
    assert len(sources) == 12 and {file.licence for file in sources.values()} == {"CC-BY-4.0"}
    base = "http://rail.eecs.berkeley.edu/datasets/offline_rl"
    assert resolve("maze2d-medium-v1") == f"{base}/maze2d/maze2d-medium-sparse-v1.hdf5"
    assert resolve("walker2d-medium-expert-v2") == f"{base}/gym_mujoco_v2/walker2d_medium_expert-v2.hdf5"
    assert all(name_for_file(url_file_name(file.url)) == name for name, file in sources.items())
    assert resolve("my-data", url="https://mirror.example/x.hdf5") == "https://mirror.example/x.hdf5"
    with pytest.raises(ConfigError, match="unknown D4RL dataset 'maze2d-huge-v1'.*maze2d-umaze-v1"):
        resolve("maze2d-huge-v1")
    with pytest.raises(ConfigError, match="not an http"):
        resolve("maze2d-umaze-v1", url="ftp://mirror.example/x.hdf5")


def test_cli_import_d4rl(tmp_path: Path) -> None:
    from imlectl.cli import data_download as cli

    file = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5")
    result = CliRunner().invoke(cli.import_app, ["d4rl", str(file), "--out", str(tmp_path / "raw")])
    assert result.exit_code == 0, result.output
    assert f"{STEPS} steps, obs dim 4, act dim 2" in result.output
    assert read_raw_artifact(tmp_path / "raw")[0].config["env"] == "hopper-medium-v2"


def test_cli_import_d4rl_error_is_a_data_error(tmp_path: Path) -> None:
    from imlectl.cli import data_download as cli

    file = _write_d4rl(tmp_path / "nan.hdf5", nan=True)
    result = CliRunner().invoke(cli.import_app, ["d4rl", str(file), "--out", str(tmp_path / "raw")])
    assert result.exit_code != 0 and isinstance(result.exception, DataError)
