"""`data prepare eth-ucy --neighbours capped|all --eval-filter clear-start|none` on hand-made raw files.

Every one of the eight files holds the same scene, five annotated frames (0.4 s apart) long: 20 walkers side by
side on the x axis, 1.2 m apart, and far from them a pair 0.3 m apart, everyone walking +y at 0.25 m/s; and a
lone walker ten minutes later (trajdata splits each file into train and val parts in time, and needs both).
With one history step and H = 2 each of the 23 tracks gives two windows. The neighbours of walker k (k = 0..19)
within 10 m are the walkers at most 8 places away, min(k, 8) + min(19 - k, 8) of them; the pair see only each
other; every agent of the scene is 21 others. The pair's 4 windows start 0.3 m apart, under the 1 m clearance,
and the lone walker's 2 have no neighbour.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import refused

from imlectl.artifacts import read_arrays, read_manifest, read_table
from imlectl.cli import main
from imlectl.datasets.eth_ucy.config import PrepareConfig, build_config
from imlectl.datasets.eth_ucy.extract import eval_candidate, neighbour_query, padded_slots
from imlectl.datasets.eth_ucy.prepare import prepare_eth_ucy
from imlectl.datasets.eth_ucy.source import RAW_NAMES
from imlectl.errors import ConfigError, DataError

WALKERS, SPACING_M = 20, 1.2
PAIR = {21: 100.0, 22: 100.3}  # track id -> x (m)
LONE, LONE_FRAME = 23, 15000  # after every file's train/val split frame (trajdata's TRAINVAL_FRAME_SPLITS)


@pytest.fixture(scope="module")
def raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    xs = {k + 1: SPACING_M * k for k in range(WALKERS)} | PAIR
    rows = [f"{10 * t}.0\t{track}.0\t{x:.2f}\t{0.1 * t:.2f}" for t in range(5) for track, x in xs.items()]
    rows += [f"{LONE_FRAME + 10 * t}.0\t{LONE}.0\t0.00\t{0.1 * t:.2f}" for t in range(5)]
    folder = tmp_path_factory.mktemp("handmade-raw")
    for name in RAW_NAMES:
        (folder / name).write_text("\n".join(rows) + "\n")
    return folder


def _config(**values: object) -> PrepareConfig:
    options = dict(train_scenes=("eth",), test_scenes=("zara1",), horizon=2, history=1, eval_scenes=40)
    return build_config("nav-h20", **(options | values))  # type: ignore[arg-type]


def _counts(out: Path) -> dict[int, list[int]]:
    """Track id -> the neighbour counts of its evaluation windows."""
    index = read_table(out / "index.parquet").to_pandas()
    mask = read_arrays(out / "windows.hdf5")["neighbours/mask"]
    counts: dict[int, list[int]] = {}
    for row in np.flatnonzero((index.split == "test").to_numpy()):
        counts.setdefault(int(float(index.agent_id[row])), []).append(int(mask[row].sum()))
    return counts


def _ok(*args: str) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    assert exit_info.value.code in (0, None)


def capped_count(k: int) -> int:
    return min(k, 8) + min(WALKERS - 1 - k, 8)


def test_capped_neighbours_and_the_clear_start_filter(raw: Path, tmp_path: Path) -> None:
    out = prepare_eth_ucy(raw, tmp_path / "capped", _config(), seed=0)
    counts = _counts(out)
    assert counts == {k + 1: [capped_count(k)] * 2 for k in range(WALKERS)}  # no window of the pair
    record = read_manifest(out).config
    assert (record["neighbours"], record["neighbour_radius_m"], record["max_neighbours"]) == ("capped", 10.0, 16)
    assert (record["eval_filter"], record["eval_start_clearance_m"], record["num_test_candidates"]) == (
        "clear-start", 1.0, 46
    )  # fmt: skip
    assert read_arrays(out / "windows.hdf5")["neighbours/mask"].shape[1] == 16
    four = prepare_eth_ucy(raw, tmp_path / "four", _config(max_neighbours=4), seed=0)
    assert _counts(four) == {k + 1: [min(capped_count(k), 4)] * 2 for k in range(WALKERS)}
    with pytest.raises(DataError, match="have only 40 window.s. with a neighbour, none closer than 1 m .* .of 46."):
        prepare_eth_ucy(raw, tmp_path / "more", _config(eval_scenes=41), seed=0)


def test_all_agents_of_the_scene_and_no_filter(raw: Path, tmp_path: Path) -> None:
    out = prepare_eth_ucy(raw, tmp_path / "all", _config(neighbours="all", eval_filter="none", eval_scenes=46), seed=0)
    assert _counts(out) == {track: [21, 21] for track in range(1, 23)} | {LONE: [0, 0]}  # the pair's are in
    arrays = read_arrays(out / "windows.hdf5")
    assert arrays["neighbours/mask"].shape[1] == 21 and arrays["neighbours/future"].shape[1] == 21
    far = np.linalg.norm(arrays["neighbours/history"][..., -1, :2] - arrays["ego/state"][:, None, :2], axis=-1)
    assert far[arrays["neighbours/mask"].astype(bool)].max() > 99.0  # no distance cap
    record = read_manifest(out).config
    assert (record["neighbours"], record["neighbour_radius_m"], record["max_neighbours"]) == ("all", None, None)
    assert (record["eval_filter"], record["eval_start_clearance_m"]) == ("none", None)


def test_neighbour_query_filter_and_slot_padding() -> None:
    capped = neighbour_query(_config())
    assert capped["max_neighbor_num"] == 16 and capped["agent_interaction_distances"]["pedestrian"] == 10.0
    assert neighbour_query(_config(neighbours="all")) == {}  # trajdata's defaults: no distance, no count cap
    window = {
        "ego_history": np.zeros((2, 4)),
        "neighbour_history": np.ones((1, 2, 4)),
        "neighbour_history_mask": np.ones((1, 2), bool),
        "neighbour_future": np.ones((1, 2, 4)),
        "neighbour_future_mask": np.ones((1, 2), bool),
        "neighbour_mask": np.ones(1, bool),
    }
    wide = padded_slots(window, 3)
    assert wide["neighbour_mask"].tolist() == [True, False, False] and wide["neighbour_future"][1:].sum() == 0
    near = window | {"neighbour_history": np.full((1, 2, 4), 0.5)}  # a neighbour 0.71 m away at the start
    assert not eval_candidate(near, _config()) and eval_candidate(near, _config(eval_filter="none"))
    assert eval_candidate(near, _config(eval_start_clearance_m=0.5))
    with pytest.raises(ConfigError, match="`neighbours` must be one of capped, all, got 'some'"):
        _config(neighbours="some")
    with pytest.raises(ConfigError, match="`eval_filter` must be one of clear-start, none, got 'clear'"):
        _config(eval_filter="clear")


def test_scene_options_from_the_cli(raw: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    windows = tmp_path / "windows"
    base = ["data", "prepare", "eth-ucy", "--raw", str(raw), "--train", "eth", "--test", "zara1", "--horizon", "2",
            "--history", "1"]  # fmt: skip
    _ok(*base, "--eval-scenes", "46", "--neighbours", "all", "--eval-filter", "none", "--out", str(windows))
    record = read_manifest(windows).config
    assert (record["neighbours"], record["eval_filter"], record["num_test"]) == ("all", "none", 46)
    evaluation = tmp_path / "eval"
    _ok("eval", "--planner", "straight", "--task", "ucy", "--data", str(windows), "--scenes", "3",
        "--out", str(evaluation))  # fmt: skip
    config = json.loads((evaluation / "manifest.json").read_text())["config"]
    assert (config["neighbours"], config["max_neighbours"], config["eval_filter"]) == ("all", None, "none")
    assert (config["summary"]["neighbours"], config["summary"]["eval_filter"]) == ("all", "none")
    capsys.readouterr()
    out = ["--out", str(tmp_path / "x")]
    refused(capsys, "--max-neighbours has no effect under --neighbours all",
            *base, "--neighbours", "all", "--max-neighbours", "4", *out)  # fmt: skip
    refused(capsys, "--eval-start-clearance has no effect under --eval-filter none",
            *base, "--eval-filter", "none", "--eval-start-clearance", "2", *out)  # fmt: skip
    refused(capsys, "--neighbours must be one of capped, all, got 'everyone'", *base, "--neighbours", "everyone", *out)
    assert not (tmp_path / "x").exists()
