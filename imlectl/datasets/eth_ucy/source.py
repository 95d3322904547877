"""Data facts of the ETH/UCY pedestrian files: where they come from, their checksums, their scenes.

Source: GitHub `StanfordASL/Trajectron-plus-plus`, folder `experiments/pedestrians/raw/raw/all_data/` at
commit 1031c7bd1a444273af378c1ec1dcca907ba59830 (the folder NVlabs/trajdata's DATASETS.md names for its
`eupeds_*` loaders). URLs and checksums are in data/sources.toml, row counts in data/eth_ucy/README.md.
ETH: Pellegrini et al., ICCV 2009 (eth, hotel). UCY: Lerner et al., Eurographics 2007 (univ, zara1, zara2).

Format: tab-separated `frame_id track_id x y`, no header; frames annotated every 10 video frames,
0.4 s apart (trajdata's EUPEDS_DT); positions in metres.
"""

from __future__ import annotations

from typing import Final

from imlectl.datasets.sources import SourceFile, dataset
from imlectl.errors import ConfigError

DATASET: Final[str] = "eth-ucy"  # its name in data/sources.toml (URLs, SHA-256s, sizes, licence)
# The eight files trajdata's eupeds loader opens (all of them, for every eupeds_* dataset).
RAW_NAMES: Final[tuple[str, ...]] = (
    "biwi_eth.txt",
    "biwi_hotel.txt",
    "crowds_zara01.txt",
    "crowds_zara02.txt",
    "crowds_zara03.txt",
    "students001.txt",
    "students003.txt",
    "uni_examples.txt",
)

# Scene names of the command line -> (trajdata env, the files that make it). trajdata's `eupeds_<scene>`
# env has the full recording of its scene files as its `test_loo` part (eupeds_dataset.TEST_SCENES).
SCENES: Final[dict[str, tuple[str, tuple[str, ...]]]] = {
    "eth": ("eupeds_eth", ("biwi_eth.txt",)),
    "hotel": ("eupeds_hotel", ("biwi_hotel.txt",)),
    "univ": ("eupeds_univ", ("students001.txt", "students003.txt")),
    "zara1": ("eupeds_zara1", ("crowds_zara01.txt",)),
    "zara2": ("eupeds_zara2", ("crowds_zara02.txt",)),
}
FULL_SCENE_PART: Final[str] = "test_loo"  # trajdata's tag for "the whole recording of this env's scenes"
RAW_DT_S: Final[float] = 0.4  # time between annotated frames (trajdata EUPEDS_DT)
FRAME_STEP: Final[int] = 10  # video frames between annotations


def raw_sources() -> dict[str, SourceFile]:
    """File name -> its catalogue entry (public URL, SHA-256), for the eight files, from data/sources.toml."""
    entries = {file.name: file for file in dataset(DATASET).files}
    missing = [name for name in RAW_NAMES if name not in entries or entries[name].sha256 is None]
    if missing:
        raise ConfigError(f"sources.toml: dataset {DATASET!r} lacks the URL or sha256 of {', '.join(missing)}")
    return {name: entries[name] for name in RAW_NAMES}


def raw_files() -> dict[str, str]:
    """File name -> SHA-256 of the eight files (data/sources.toml)."""
    return {name: str(file.sha256) for name, file in raw_sources().items()}
