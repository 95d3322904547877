"""Data facts of the ETH/UCY pedestrian files: where they come from, their checksums, their scenes.

Source: GitHub `StanfordASL/Trajectron-plus-plus`, folder `experiments/pedestrians/raw/raw/all_data/` at
commit 1031c7bd1a444273af378c1ec1dcca907ba59830 (the folder NVlabs/trajdata's DATASETS.md names for its
`eupeds_*` loaders); checksums and row counts as listed in ../shared/data/eth_ucy/README.md.
ETH: Pellegrini et al., ICCV 2009 (eth, hotel). UCY: Lerner et al., Eurographics 2007 (univ, zara1, zara2).

Format: tab-separated `frame_id track_id x y`, no header; frames annotated every 10 video frames,
0.4 s apart (trajdata's EUPEDS_DT); positions in metres.
"""

from __future__ import annotations

from typing import Final

SOURCE_REPOSITORY: Final[str] = "StanfordASL/Trajectron-plus-plus"
SOURCE_COMMIT: Final[str] = "1031c7bd1a444273af378c1ec1dcca907ba59830"
SOURCE_FOLDER: Final[str] = "experiments/pedestrians/raw/raw/all_data"
SOURCE_URL: Final[str] = (
    f"https://raw.githubusercontent.com/{SOURCE_REPOSITORY}/{SOURCE_COMMIT}/{SOURCE_FOLDER}/{{file}}"
)

# The eight files trajdata's eupeds loader opens (all of them, for every eupeds_* dataset) -> SHA-256.
RAW_FILES: Final[dict[str, str]] = {
    "biwi_eth.txt": "cf8d3fd342a15f409ebc2a1fc76b91a0f06390bd21f1e11410f3859331ab082b",
    "biwi_hotel.txt": "9caa771bb9153d6b809dd0916b6f86761b641e6bbb15e766c1de3133fbbb7fcf",
    "crowds_zara01.txt": "1147a1962a09abfb86f28c6cddcac862e095a0cf129b3016385b69eacdd09d85",
    "crowds_zara02.txt": "8a649d0f8c9ae75c87c4d23a85f892786b0aa30266e996c7be03e69dafff22ff",
    "crowds_zara03.txt": "16b3e899932c4baacd07f45013d5b921f90bc5a29eb2b0fe42f4d7c904ac3108",
    "students001.txt": "a6d87f278d94136fe39b8be91555487a29ac77259ae403b9dba2d5c18caf7b5b",
    "students003.txt": "e25798b660634330aa89f8bb259425de720e84d0873902726c1d1f4ccff21d6c",
    "uni_examples.txt": "61f432c0ab3070ed0ef150fbeabcd7baf839cab5495a46e6105bd747f0a092a7",
}
RAW_ROWS: Final[dict[str, int]] = {
    "biwi_eth.txt": 5492,
    "biwi_hotel.txt": 6543,
    "crowds_zara01.txt": 5153,
    "crowds_zara02.txt": 9722,
    "crowds_zara03.txt": 5005,
    "students001.txt": 21813,
    "students003.txt": 17953,
    "uni_examples.txt": 2747,
}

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


def source_url(file: str) -> str:
    """The public URL of one raw file."""
    return SOURCE_URL.format(file=file)
