"""The official D4RL datasets imlectl knows by name, and where they are published.

Names, URLs and licence are in the catalogue data/sources.toml (dataset `d4rl`), following
Farama-Foundation/D4RL (`d4rl/infos.py`): the sparse-reward Maze2D v1 files and the gym-MuJoCo v2 locomotion
files. `name_for_file` needs no catalogue: it applies D4RL's file naming, so importing a local file works
without the data folder.
"""

from __future__ import annotations

import re
from typing import Final
from urllib.parse import urlsplit

from imlectl.datasets.sources import SourceFile, dataset
from imlectl.errors import ConfigError

DATASET: Final[str] = "d4rl"  # its name in data/sources.toml
MAZE2D_LAYOUTS: Final[tuple[str, ...]] = ("umaze", "medium", "large")
LOCOMOTION_ENVS: Final[tuple[str, ...]] = ("halfcheetah", "hopper", "walker2d")
LOCOMOTION_DATASETS: Final[tuple[str, ...]] = ("medium", "medium-replay", "medium-expert")
_MAZE2D_FILE = re.compile(rf"maze2d-({'|'.join(MAZE2D_LAYOUTS)})-sparse-v1\.hdf5")
_LOCOMOTION_FILE = re.compile(
    rf"({'|'.join(LOCOMOTION_ENVS)})_({'|'.join(d.replace('-', '_') for d in LOCOMOTION_DATASETS)})-v2\.hdf5"
)


def d4rl_sources() -> dict[str, SourceFile]:
    """Dataset name (as D4RL's gym ids, e.g. "hopper-medium-replay-v2") -> its catalogue entry."""
    return {file.name: file for file in dataset(DATASET).files}


def resolve(name: str, url: str | None = None) -> str:
    """The URL to download `name` from: `url` (a mirror) when given, else the catalogue's.

    Raises ConfigError for an unknown name without a `url`, or for a URL that is not http(s).
    """
    if url is not None:
        if urlsplit(url).scheme not in ("http", "https"):
            raise ConfigError(f"{url}: not an http:// or https:// URL")
        return url
    sources = d4rl_sources()
    if name not in sources:
        known = ", ".join(sources)
        raise ConfigError(f"unknown D4RL dataset {name!r}; known: {known} (or give its URL)")
    return sources[name].url


def name_for_file(file_name: str) -> str | None:
    """The D4RL name of an official file name (hopper_medium_replay-v2.hdf5 -> hopper-medium-replay-v2)."""
    if match := _MAZE2D_FILE.fullmatch(file_name):
        return f"maze2d-{match.group(1)}-v1"
    if match := _LOCOMOTION_FILE.fullmatch(file_name):
        return f"{match.group(1)}-{match.group(2).replace('_', '-')}-v2"
    return None
