"""The official D4RL datasets imlectl knows by name, and where they are published.

Names and URLs follow Farama-Foundation/D4RL (`d4rl/infos.py`): the sparse-reward Maze2D v1 files and the
gym-MuJoCo v2 locomotion files, all served over plain HTTP by rail.eecs.berkeley.edu.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Final
from urllib.parse import urlsplit

from imlectl.errors import ConfigError

BASE_URL: Final[str] = "http://rail.eecs.berkeley.edu/datasets/offline_rl"
MAZE2D_LAYOUTS: Final[tuple[str, ...]] = ("umaze", "medium", "large")
LOCOMOTION_ENVS: Final[tuple[str, ...]] = ("halfcheetah", "hopper", "walker2d")
LOCOMOTION_DATASETS: Final[tuple[str, ...]] = ("medium", "medium-replay", "medium-expert")


def _catalog() -> dict[str, str]:
    urls = {f"maze2d-{maze}-v1": f"{BASE_URL}/maze2d/maze2d-{maze}-sparse-v1.hdf5" for maze in MAZE2D_LAYOUTS}
    for env in LOCOMOTION_ENVS:
        for dataset in LOCOMOTION_DATASETS:
            file_name = f"{env}_{dataset.replace('-', '_')}-v2.hdf5"
            urls[f"{env}-{dataset}-v2"] = f"{BASE_URL}/gym_mujoco_v2/{file_name}"
    return urls


# Dataset name (as D4RL's gym ids, e.g. "hopper-medium-replay-v2") -> official download URL.
D4RL_DATASETS: Final[Mapping[str, str]] = MappingProxyType(_catalog())


def resolve(name: str, url: str | None = None) -> str:
    """The URL to download `name` from: `url` (a mirror) when given, else the official one.

    Raises ConfigError for an unknown name without a `url`, or for a URL that is not http(s).
    """
    if url is not None:
        if urlsplit(url).scheme not in ("http", "https"):
            raise ConfigError(f"{url}: not an http:// or https:// URL")
        return url
    if name not in D4RL_DATASETS:
        known = ", ".join(D4RL_DATASETS)
        raise ConfigError(f"unknown D4RL dataset {name!r}; known: {known} (or give its URL)")
    return D4RL_DATASETS[name]


def name_for_file(file_name: str) -> str | None:
    """The catalog name of an official file name (hopper_medium_replay-v2.hdf5 -> hopper-medium-replay-v2)."""
    for name, url in D4RL_DATASETS.items():
        if url.rsplit("/", 1)[-1] == file_name:
            return name
    return None
