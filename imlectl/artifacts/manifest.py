"""`manifest.json`: what an artifact is, which stage wrote it, from what, and with which config."""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from imlectl import __version__
from imlectl.artifacts.atomic import MANIFEST_NAME, backup_path
from imlectl.artifacts.hash_cache import cached_sha256, hash_file, remember
from imlectl.artifacts.registry import artifact_kind, current_kind
from imlectl.errors import ArtifactError

_CHUNK = 1 << 20
_READ_ATTEMPTS = 20  # a read that meets a writer's renames tries again, 0.1 s apart
_RETRY_S = 0.1


@dataclass(frozen=True)
class Manifest:
    """The manifest of one artifact folder."""

    kind: str  # a kind of imlectl/artifacts/registry.py, e.g. "trajectories", "windows", "checkpoint"
    schema_version: int  # bumped when the files of this kind change incompatibly
    stage: str  # the command that wrote it, e.g. "data generate maze2d"
    config: dict[str, Any]  # the resolved config of that stage
    inputs: list[dict[str, str]] = field(default_factory=list)  # [{"path", "sha256"}]
    files: dict[str, str] = field(default_factory=dict)  # data file name -> sha256
    package_version: str = __version__


def file_sha256(path: Path) -> str:
    """The hex SHA-256 of a file, or of every file under a folder (sorted by relative path)."""
    path = Path(path)
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode())
        with open(file, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                digest.update(chunk)
    return digest.hexdigest()


def input_record(path: Path) -> dict[str, str]:
    """The manifest entry for one input: its path and the sha256 of its content."""
    path = Path(path)
    target = path / MANIFEST_NAME if (path / MANIFEST_NAME).exists() else path
    return {"path": str(path), "sha256": file_sha256(target)}


def write_manifest(folder: Path, manifest: Manifest) -> None:
    """Hash every data file in `folder` into the manifest and write it there."""
    folder = Path(folder)
    files = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MANIFEST_NAME:
            files[str(p.relative_to(folder))] = digest = hash_file(p)
            remember(p, digest)
    record = asdict(manifest) | {"files": files}
    (folder / MANIFEST_NAME).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")


def read_manifest(folder: Path, kind: str | tuple[str, ...] | None = None) -> Manifest:
    """Read and check an artifact's manifest and verify its files' sha256; one-line ArtifactError when wrong.

    A legacy kind is read as the current kind it maps to (`registry.current_kind`); `kind` may name either.
    Readers rename nothing: a read that meets a writer replacing the folder tries again; a folder left only as
    `.NAME.previous` (a writer killed between its two renames) is refused until a writer restores it.
    """
    folder = Path(folder)
    attempts = 0
    while True:
        identity = _identity(folder)
        try:
            return _read_checked(folder, kind)
        except ArtifactError:
            stranded = identity is None and backup_path(folder).exists()
            attempts += 1
            if attempts == _READ_ATTEMPTS or not (stranded or identity != _identity(folder)):
                if stranded:
                    raise ArtifactError(
                        f"{folder}: missing, its previous version waits in {backup_path(folder).name} (a write was "
                        "killed); rerun the command that writes it (train: with `resume`) to restore it"
                    ) from None
                raise
        time.sleep(_RETRY_S)


def _identity(folder: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(folder)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino


def _read_checked(folder: Path, kind: str | tuple[str, ...] | None) -> Manifest:
    if not folder.exists():
        raise ArtifactError(f"{folder}: no such artifact folder")
    path = folder / MANIFEST_NAME
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; {folder} is not an imlectl artifact")
    try:
        record = json.loads(path.read_text())
        written = Manifest(**record)
        manifest = replace(written, kind=current_kind(written.kind, written.config))
    except (json.JSONDecodeError, TypeError) as exc:
        raise ArtifactError(f"{path}: not a valid manifest ({exc})") from None
    wanted = (kind,) if isinstance(kind, str) else kind
    if wanted and manifest.kind not in wanted and written.kind not in wanted:
        raise ArtifactError(
            f"{folder}: expected an artifact of kind {' or '.join(wanted)!s}, found kind {manifest.kind!r}"
        )
    for name, sha256 in manifest.files.items():
        file = folder / name
        if not file.is_file():
            raise ArtifactError(f"{file}: listed in the manifest but missing")
        try:
            actual = cached_sha256(file)
        except OSError as exc:
            raise ArtifactError(f"{file}: cannot be read ({exc.strerror})") from None
        if actual != sha256:
            raise ArtifactError(
                f"{file}: corrupt, its sha256 differs from the one in {MANIFEST_NAME} (changed after it was "
                "written); rewrite the artifact"
            )
    return manifest


def config_value(folder: Path, manifest: Manifest, key: str, kind: type) -> Any:
    """`manifest.config[key]`, which must be a `kind` (int: not a bool or float); one-line ArtifactError if not."""
    value = manifest.config.get(key)
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        found = "missing" if key not in manifest.config else f"{value!r}"
        raise ArtifactError(f"{Path(folder) / MANIFEST_NAME}: config {key!r} must be {kind.__name__}, found {found}")
    return value


def check_schema(folder: Path, manifest: Manifest, supported: int | None = None) -> None:
    """Refuse an artifact written with a schema this version cannot read: one other than `supported`, by default
    the schema version registered for the manifest's kind (imlectl/artifacts/registry.py)."""
    if supported is None:
        record = artifact_kind(manifest.kind)
        if record is None:
            raise ArtifactError(f"{folder}: kind {manifest.kind!r} is not an imlectl artifact kind")
        supported = record.schema_version
    if manifest.schema_version != supported:
        raise ArtifactError(
            f"{folder}: {manifest.kind} schema version {manifest.schema_version}, "
            f"this imlectl reads version {supported}"
        )
