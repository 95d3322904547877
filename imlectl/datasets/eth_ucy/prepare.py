"""`imlectl data prepare eth-ucy`: raw ETH/UCY files -> labelled navigation windows (`eth-ucy-windows`).

Steps: check the inputs (config, the eight files, every row, that some track is long enough); build the
train windows of the train scenes and a seeded evaluation set of `eval_scenes` windows of the test scenes
(trajdata, extract.py); augment the train windows (augment.py); label every window (labels.py); write
`windows.hdf5` + `index.parquet` + `manifest.json` atomically. The same inputs and seed give the same bytes.

Deviation: the test split holds only the evaluation set (the paper evaluates on 500 UCY scenes, and does
not say how it picks them). By default (`eval_filter` "clear-start") it is drawn uniformly over the test
windows that have at least one neighbour and start with every neighbour at least `eval_start_clearance_m`
(1 m) away: UCY pedestrians often walk in pairs closer than 0.5 m, and a scene that starts in collision
tests no planner. `eval_filter` "none" draws over every test window. The other test windows are not stored.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import Final

import numpy as np

from imlectl.artifacts import (
    Manifest,
    atomic_directory,
    claim_output,
    file_sha256,
    input_record,
    write_arrays,
    write_manifest,
    write_table,
)
from imlectl.artifacts.atomic import scratch_directory
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.datasets.eth_ucy.augment import Transforms, augment_windows, identity_transforms
from imlectl.datasets.eth_ucy.config import PrepareConfig
from imlectl.datasets.eth_ucy.extract import Windows, concatenate, draw_eval_windows, extract_windows, open_dataset
from imlectl.datasets.eth_ucy.labels import ego_controls, label_windows, neighbour_prediction
from imlectl.datasets.eth_ucy.raw import longest_track_s, parse_raw_file, read_raw_folder
from imlectl.datasets.eth_ucy.source import RAW_NAMES, SCENES
from imlectl.errors import DataError

NAV_WINDOWS_KIND: Final[str] = "eth-ucy-windows"
NAV_WINDOWS_SCHEMA_VERSION: Final[int] = 1
register_kind(
    ArtifactKind(
        NAV_WINDOWS_KIND,
        NAV_WINDOWS_SCHEMA_VERSION,
        "ETH/UCY navigation windows with CBF/CLF labels and the seeded UCY evaluation set",
        "imlectl.cli.inspectors:eth_ucy_windows",
    )
)
WINDOWS_FILE: Final[str] = "windows.hdf5"
INDEX_FILE: Final[str] = "index.parquet"

Progress = Callable[[int], None]
OnTotal = Callable[[int], None]


def check_inputs(raw: Path, config: PrepareConfig) -> dict[str, str]:
    """Check the raw folder, every row and the track lengths; return each file's sha256."""
    folder = read_raw_folder(raw)
    longest = {name: longest_track_s(parse_raw_file(folder / name)) for name in RAW_NAMES}
    need = round((config.history + config.horizon) * config.dt_s, 6)
    for split, scenes in (("train", config.train_scenes), ("test", config.test_scenes)):
        files = [file for scene in scenes for file in SCENES[scene][1]]
        found = max(longest[file] for file in files)
        if need > found:
            raise DataError(
                f"`horizon` {config.horizon} at `dt_s` {config.dt_s:g} s with {config.history} history steps needs "
                f"tracks of {need:g} s; the longest {split} track ({', '.join(scenes)}) lasts {found:g} s"
            )
    return {name: file_sha256(folder / name) for name in RAW_NAMES}


def prepare_eth_ucy(
    raw: Path,
    out: Path,
    config: PrepareConfig,
    seed: int = 0,
    preset: str | None = None,
    progress: Progress | None = None,
    on_total: OnTotal | None = None,
) -> Path:
    """Write the `eth-ucy-windows` artifact `out` from the raw files in `raw` (see the module docstring)."""
    raw, out = Path(raw), Path(out)
    checksums = check_inputs(raw, config)
    with claim_output(out, NAV_WINDOWS_KIND, [raw]):  # the lock, held from the first read to the write
        with scratch_directory(out) as cache:  # trajdata's cache
            train_set = open_dataset(raw, config.train_scenes, config, cache)
            test_set = open_dataset(raw, config.test_scenes, config, cache)
            if on_total is not None:
                on_total(len(train_set) + config.eval_scenes)
            if len(train_set) == 0:
                raise DataError(f"no train window of {config.horizon} steps in {', '.join(config.train_scenes)}")
            train = extract_windows(train_set, range(len(train_set)), config, progress)
            test, candidates = draw_eval_windows(
                test_set, config.eval_scenes, np.random.default_rng([seed, 0]), config, progress
            )
        if test is None or len(test) < config.eval_scenes:
            found = 0 if test is None else len(test)
            kept = (
                "window(s)"
                if config.eval_filter == "none"
                else f"window(s) with a neighbour, none closer than {config.eval_start_clearance_m:g} m at the start"
            )
            raise DataError(
                f"`eval_scenes` {config.eval_scenes}: the test scenes ({', '.join(config.test_scenes)}) have only "
                f"{found} {kept} (of {candidates})"
            )
        augmented, transforms = augment_windows(train, config, np.random.default_rng([seed, 1]))
        windows = concatenate([augmented, test])
        test_transforms = identity_transforms(len(test))
        all_transforms = Transforms(
            **{k: np.concatenate([v, vars(test_transforms)[k]]) for k, v in vars(transforms).items()}
        )
        # window ids of the originals: train copies follow their original, test windows come after the train split
        ids = np.concatenate([transforms.source * (config.augment + 1), len(augmented) + test_transforms.source])
        all_transforms = replace(all_transforms, source=ids)
        split = np.array(["train"] * len(augmented) + ["test"] * len(test))
        counts = {
            "num_windows": len(windows),
            "num_train": len(augmented),
            "num_train_original": len(train),
            "num_test": len(test),
            "num_test_candidates": candidates,
        }
        record = {
            "dataset": "eth-ucy",
            "preset": preset,
            **config.as_dict(),
            **counts,
            "seed": seed,
            "frame": "world (metres), as recorded; augmented copies rotated about the ego's current position",
            "raw_sha256": checksums,
            "trajdata_version": metadata.version("trajdata"),
        }
        write_windows_artifact(out, windows, all_transforms, split, config, record, raw)
    return out


def write_windows_artifact(
    out: Path,
    windows: Windows,
    transforms: Transforms,
    split: np.ndarray,
    config: PrepareConfig,
    record: dict[str, object],
    raw: Path,
) -> None:
    """Label `windows` and write them with their index and manifest."""
    steps, columns = label_windows(windows, config)
    positions, controls = ego_controls(windows, config.dt_s)
    f32 = np.float32
    arrays = {
        "ego/history": windows.ego_history.astype(f32),
        "ego/state": windows.ego_history[:, -1].astype(f32),
        "ego/goal": positions[:, -1].astype(f32),
        "ego/future_positions": positions[:, 1:].astype(f32),
        "ego/controls": controls.astype(f32),
        "neighbours/history": windows.neighbour_history.astype(f32),
        "neighbours/history_mask": windows.neighbour_history_mask,
        "neighbours/future": windows.neighbour_future.astype(f32),
        "neighbours/future_mask": windows.neighbour_future_mask,
        "neighbours/mask": windows.neighbour_mask,
        "neighbours/prediction_cv": neighbour_prediction(windows, config.horizon, config.dt_s).astype(f32),
        **{f"labels/{name}": value.astype(f32) for name, value in steps.items()},
    }
    index = {
        "window_id": np.arange(len(windows), dtype=np.int64),
        "split": split,
        "scene_set": windows.scene_set,
        "scene": windows.scene,
        "agent_id": windows.agent_id,
        "time_step": windows.time_step,
        "time_s": np.round(windows.time_step * config.dt_s, 6),
        "eval_set": split == "test",
        "source_window": transforms.source.astype(np.int64),
        "copy_id": transforms.copy.astype(np.int64),
        "augmented": transforms.copy > 0,
        "transforms": np.array(transforms.names()),
        "rotation_rad": transforms.rotation_rad,
        "translation_x_m": transforms.translation[:, 0],
        "translation_y_m": transforms.translation[:, 1],
        "smoothed": transforms.smoothed,
        **columns,
    }
    with atomic_directory(out, NAV_WINDOWS_KIND, [raw]) as tmp:
        write_arrays(tmp / WINDOWS_FILE, arrays, attrs={"dt_s": config.dt_s, "horizon": config.horizon})
        write_table(tmp / INDEX_FILE, index)
        stage = "data prepare eth-ucy"
        write_manifest(tmp, Manifest(NAV_WINDOWS_KIND, NAV_WINDOWS_SCHEMA_VERSION, stage, record, [input_record(raw)]))
