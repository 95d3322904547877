"""The repository's `data/` folder and its catalogue `data/sources.toml` (public URL, sha256, size, licence).

`data_dir()` is `$IMLECTL_DATA` when set, else the `data/` folder beside the `imlectl` package (a checkout, or
an editable install). A wheel installed without a checkout has no such folder, and every function here then
raises one ConfigError that says to set IMLECTL_DATA.
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Final
from urllib.parse import urlsplit

from imlectl.errors import ConfigError

DATA_ENV: Final[str] = "IMLECTL_DATA"
CATALOGUE_NAME: Final[str] = "sources.toml"
CATALOGUE_SCHEMA: Final[int] = 1
_SHA256 = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class SourceFile:
    """One file of the catalogue: what a download fetches (`url`, `sha256`, `size`) and the file it becomes."""

    dataset: str
    name: str  # the file in data/<folder>
    url: str
    sha256: str | None
    size: int | None
    licence: str


@dataclass(frozen=True)
class Dataset:
    """A dataset of the catalogue: its folder in data/ (None: no local copy), its source, its files in order."""

    name: str
    folder: Path | None
    source: str
    licence_note: str
    files: tuple[SourceFile, ...]


def data_dir() -> Path:
    """The data folder: `$IMLECTL_DATA`, else `<checkout>/data`; ConfigError when it has no sources.toml."""
    override = os.environ.get(DATA_ENV)
    if override:
        path = Path(override).expanduser()
        if not (path / CATALOGUE_NAME).is_file():
            raise ConfigError(
                f"{DATA_ENV}={override}: no {CATALOGUE_NAME} there; point it at a copy of the repository's data/"
            )
        return path
    path = Path(__file__).resolve().parents[2] / "data"
    if not (path / CATALOGUE_NAME).is_file():
        raise ConfigError(
            f"no data folder beside the imlectl package ({path}); set {DATA_ENV} to a copy of the repository's data/"
        )
    return path


def dataset(name: str) -> Dataset:
    """The catalogue entry `name` (eth-ucy, policies, d4rl) of the current data folder."""
    path = data_dir() / CATALOGUE_NAME
    datasets = load_catalogue(path)
    if name not in datasets:
        raise ConfigError(f"{path}: no dataset {name!r}; it has {', '.join(datasets)}")
    return datasets[name]


def load_catalogue(path: Path) -> dict[str, Dataset]:
    """Read and check a sources.toml; a bad file raises ConfigError naming it and the entry."""
    path = Path(path).resolve()
    try:
        document = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the catalogue ({exc})") from None
    if document.get("schema") != CATALOGUE_SCHEMA:
        raise ConfigError(f"{path}: schema must be {CATALOGUE_SCHEMA}, found {document.get('schema')!r}")
    datasets = document.get("dataset")
    if not isinstance(datasets, dict) or not datasets:
        raise ConfigError(f"{path}: no [dataset.<name>] tables")
    files: dict[str, list[SourceFile]] = {name: [] for name in datasets}
    for index, entry in enumerate(document.get("file", [])):
        where = f"{path}: [[file]] {index + 1}"
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: must be a table")
        file = _source_file(where, entry)
        if file.dataset not in files:
            raise ConfigError(f"{where}: dataset {file.dataset!r} has no [dataset.{file.dataset}] table")
        files[file.dataset].append(file)
    result = {}
    for name, table in datasets.items():
        where = f"{path}: [dataset.{name}]"
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: must be a table")
        folder = _string(where, table, "folder") if "folder" in table else None
        result[name] = Dataset(
            name=name,
            folder=None if folder is None else path.parent / folder,
            source=_string(where, table, "source"),
            licence_note=str(table.get("licence_note", "")),
            files=tuple(files[name]),
        )
    return result


def _source_file(where: str, entry: dict[str, object]) -> SourceFile:
    name = _string(where, entry, "name")
    where = f"{where} ({name})"
    url = _string(where, entry, "url")
    if urlsplit(url).scheme not in ("http", "https"):
        raise ConfigError(f"{where}: url must be http:// or https://, found {url!r}")
    sha256 = entry.get("sha256")
    if sha256 is not None and not (isinstance(sha256, str) and _SHA256.fullmatch(sha256)):
        raise ConfigError(f"{where}: sha256 must be 64 lowercase hex digits, found {sha256!r}")
    size = entry.get("size")
    if size is not None and (not isinstance(size, int) or isinstance(size, bool) or size < 0):
        raise ConfigError(f"{where}: size must be a byte count, found {size!r}")
    return SourceFile(
        dataset=_string(where, entry, "dataset"),
        name=name,
        url=url,
        sha256=sha256,
        size=size,
        licence=_string(where, entry, "licence"),
    )


def _string(where: str, table: dict[str, object], key: str) -> str:
    value = table.get(key)
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: {key!r} must be a non-empty string")
    return value


def local_folder(entry: Dataset) -> Path:
    """The folder of a dataset that has a local copy in data/; ConfigError for one that has none."""
    if entry.folder is None:
        raise ConfigError(f"dataset {entry.name!r} has no folder in the data folder; download it")
    return entry.folder
