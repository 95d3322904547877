"""The `raw-eth-ucy` artifact: the eight ETH/UCY text files, checksummed, plus a manifest.

`download_eth_ucy` fetches them from their public URLs (data/sources.toml) with
`imlectl.datasets.d4rl.download.download_file`; `import_eth_ucy` copies a local folder (by default the copy in
data/eth_ucy). Both verify every SHA-256 (data/sources.toml) and write the folder atomically.
`read_raw_folder` resolves the `--raw` input of `data prepare eth-ucy` (such an artifact, or a plain folder
holding the eight files) and `parse_raw_file` checks every row, so bad input fails here with its file and
line, not inside trajdata.
"""

from __future__ import annotations

import logging
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Final

import numpy as np

from imlectl.artifacts import Manifest, atomic_directory, file_sha256, read_manifest, write_manifest
from imlectl.artifacts.manifest import MANIFEST_NAME, check_schema
from imlectl.artifacts.registry import ArtifactKind, register_kind
from imlectl.datasets.eth_ucy.source import DATASET, FRAME_STEP, RAW_DT_S, RAW_NAMES, raw_files, raw_sources
from imlectl.datasets.sources import dataset, local_folder
from imlectl.errors import DataError

logger = logging.getLogger(__name__)

RAW_ETH_UCY_KIND: Final[str] = "raw-eth-ucy"
RAW_ETH_UCY_SCHEMA_VERSION: Final[int] = 1
register_kind(
    ArtifactKind(
        RAW_ETH_UCY_KIND,
        RAW_ETH_UCY_SCHEMA_VERSION,
        "the eight ETH/UCY text files with their checksums",
    )
)
FileProgress = Callable[[str], None]  # called with each file's name once it is in place


def _check_present(folder: Path) -> None:
    missing = [name for name in RAW_NAMES if not (folder / name).is_file()]
    if missing:
        raise DataError(f"{folder}: missing raw file(s) {', '.join(missing)} (ETH/UCY needs all eight)")


def _check_checksums(folder: Path, expected: dict[str, str]) -> None:
    found = {name: file_sha256(folder / name) for name in expected}
    wrong = [name for name, digest in expected.items() if found[name] != digest]
    if wrong:
        details = "; ".join(f"{name} expected {expected[name][:12]}…, found {found[name][:12]}…" for name in wrong)
        raise DataError(f"{folder}: sha256 mismatch for {len(wrong)} file(s): {details}")


def _raw_config(origin: str, sha256: dict[str, str]) -> dict[str, object]:
    return {
        "dataset": "eth-ucy",
        "origin": origin,
        "source": dataset(DATASET).source,
        "sha256": sha256,
        "dt_s": RAW_DT_S,
        "units": "metres",
    }


def default_raw_dir() -> Path:
    """The copy of the eight files in the data folder (data/eth_ucy, or $IMLECTL_DATA/eth_ucy)."""
    return local_folder(dataset(DATASET))


def import_eth_ucy(source: Path | None, out: Path, progress: FileProgress | None = None) -> Path:
    """Verify the eight files in folder `source` (default: `default_raw_dir()`) and copy them into `out`."""
    source = default_raw_dir() if source is None else Path(source)
    if not source.is_dir():
        raise DataError(f"{source}: no such folder")
    _check_present(source)
    expected = raw_files()
    _check_checksums(source, expected)
    config = _raw_config(str(source), expected)
    with atomic_directory(Path(out), RAW_ETH_UCY_KIND, [source]) as tmp:
        for name in RAW_NAMES:
            shutil.copyfile(source / name, tmp / name)
            if progress is not None:
                progress(name)
        write_manifest(tmp, Manifest(RAW_ETH_UCY_KIND, RAW_ETH_UCY_SCHEMA_VERSION, "data download eth-ucy", config))
    return Path(out)


def download_eth_ucy(out: Path, progress: FileProgress | None = None, timeout_s: float = 60.0) -> Path:
    """Download the eight files from their public URLs, verify each, and write the raw artifact `out`."""
    from imlectl.datasets.d4rl.download import download_file

    sources = raw_sources()
    expected = {name: str(file.sha256) for name, file in sources.items()}
    origin = sources[RAW_NAMES[0]].url.rsplit("/", 1)[0] + "/<file>"
    config = _raw_config(origin, expected)
    with atomic_directory(Path(out), RAW_ETH_UCY_KIND) as tmp:
        for name, file in sources.items():
            download_file(file.url, tmp / name, sha256=file.sha256, timeout_s=timeout_s)
            if progress is not None:
                progress(name)
        write_manifest(tmp, Manifest(RAW_ETH_UCY_KIND, RAW_ETH_UCY_SCHEMA_VERSION, "data download eth-ucy", config))
    return Path(out)


def read_raw_folder(path: Path) -> Path:
    """The folder holding the eight files: a raw-eth-ucy artifact, or a plain folder (not checksummed)."""
    path = Path(path)
    if (path / MANIFEST_NAME).is_file():
        manifest = read_manifest(path, RAW_ETH_UCY_KIND)
        check_schema(path, manifest, RAW_ETH_UCY_SCHEMA_VERSION)
    elif not path.is_dir():
        raise DataError(f"{path}: no such folder")
    else:
        logger.info("%s is a plain folder, not a raw-eth-ucy artifact; its checksums are not verified", path)
    _check_present(path)
    return path


def parse_raw_file(path: Path) -> np.ndarray:
    """(rows, 4) float64 `frame, track, x, y` of one raw file; DataError naming the first bad line.

    Checks what trajdata's loader assumes: four tab-separated finite numbers per row, integer frame and
    track ids, frames on the 10-frame grid, no duplicate (frame, track), no gaps inside a track.
    """
    path = Path(path)
    rows: list[list[float]] = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.rstrip().split("\t")
        try:
            values = [float(field) for field in fields]
        except ValueError:
            values = []
        if len(values) != 4 or not all(math.isfinite(v) for v in values):
            raise DataError(f"{path.name} line {number}: expected 4 tab-separated numbers, found {line[:60]!r}")
        if values[0] != int(values[0]) or values[1] != int(values[1]):
            raise DataError(f"{path.name} line {number}: frame and track ids must be integers, found {line[:60]!r}")
        rows.append(values)
    if not rows:
        raise DataError(f"{path.name}: no rows")
    array = np.asarray(rows, dtype=np.float64)
    _check_tracks(path.name, array)
    return array


def _check_tracks(name: str, rows: np.ndarray) -> None:
    frames = rows[:, 0].astype(np.int64)
    if np.any((frames - frames.min()) % FRAME_STEP):
        raise DataError(f"{name}: frame ids must lie on a grid of {FRAME_STEP} frames")
    steps = (frames - frames.min()) // FRAME_STEP
    tracks = rows[:, 1].astype(np.int64)
    order = np.lexsort((steps, tracks))
    same_track = tracks[order][1:] == tracks[order][:-1]
    gaps = np.diff(steps[order])[same_track]
    if np.any(gaps == 0):
        raise DataError(f"{name}: a track has two rows for the same frame")
    if np.any(gaps > 1):
        track = tracks[order][1:][same_track][np.argmax(gaps > 1)]
        raise DataError(f"{name}: track {track} has missing frames (trajdata needs contiguous tracks)")


def longest_track_s(rows: np.ndarray) -> float:
    """Duration of the longest track of a parsed file, in seconds."""
    steps = (rows[:, 0] - rows[:, 0].min()) / FRAME_STEP
    tracks = rows[:, 1]
    longest = 0.0
    for track in np.unique(tracks):
        frames = steps[tracks == track]
        longest = max(longest, float(frames.max() - frames.min()))
    return longest * RAW_DT_S
