from pathlib import Path

import numpy as np
import pytest

from imlectl.artifacts import read_table
from imlectl.datasets.windows import build_windows, load_windows, segment_bounds
from imlectl.errors import DataError


def _arrays(steps: int, terminals_at: tuple[int, ...] = ()) -> dict[str, np.ndarray]:
    terminals = np.zeros(steps, bool)
    terminals[list(terminals_at)] = True
    rng = np.random.default_rng(0)
    return {
        "observations": rng.normal(size=(steps, 4)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(steps, 2)).astype(np.float32),
        "rewards": np.ones(steps, np.float32),
        "terminals": terminals,
        "timeouts": np.zeros(steps, bool),
    }


def test_segments_split_after_terminal_steps() -> None:
    breaks = np.zeros(10, bool)
    breaks[[3, 9]] = True
    assert segment_bounds(10, breaks) == [(0, 4), (4, 10)]


def test_windows_stay_inside_segments_and_normalise_to_unit_range() -> None:
    built = build_windows(_arrays(20, terminals_at=(9,)), "hopper-medium-v2", horizon=5, stride=1)
    assert built["starts"].tolist() == [0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15]
    assert built["rows"].min() == pytest.approx(-1) and built["rows"].max() == pytest.approx(1)
    # reward 1 everywhere: the return-to-go at a segment's start is (1 - 0.99^10) / 0.01
    assert built["return_to_go"][0] == pytest.approx((1 - 0.99**10) / 0.01)


def test_horizon_longer_than_every_segment_is_a_clear_error() -> None:
    with pytest.raises(DataError, match="--horizon 50 is longer than every segment of the data \\(longest 20"):
        build_windows(_arrays(20), "hopper-medium-v2", horizon=50, stride=1)


def test_prepared_artifact_round_trips(umaze_windows: Path) -> None:
    windows = load_windows(umaze_windows)
    assert windows.horizon == 32 and windows.transition_dim == 6 and windows.condition_dim == 8
    index = read_table(umaze_windows / "index.parquet", required=("window_id", "start", "return_to_go"))
    assert index.num_rows == len(windows.starts)
    raw = windows.normalizer.unnormalize(windows.trajectories[:3])
    assert np.allclose(windows.normalizer.normalize(raw), windows.trajectories[:3], atol=1e-5)
