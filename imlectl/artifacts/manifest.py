"""`manifest.json`: what an artifact is, which stage wrote it, from what, and with which config."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from imlectl import __version__
from imlectl.artifacts.atomic import recover
from imlectl.errors import ArtifactError

MANIFEST_NAME = "manifest.json"
_CHUNK = 1 << 20


@dataclass(frozen=True)
class Manifest:
    """The manifest of one artifact folder."""

    kind: str  # e.g. "trajectories", "windows", "checkpoint", "metrics"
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
    files = {
        str(p.relative_to(folder)): file_sha256(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != MANIFEST_NAME
    }
    record = asdict(manifest) | {"files": files}
    (folder / MANIFEST_NAME).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")


def read_manifest(folder: Path, kind: str | tuple[str, ...] | None = None) -> Manifest:
    """Read and check an artifact's manifest; raise ArtifactError with one line when it is wrong."""
    folder = Path(folder)
    recover(folder)
    if not folder.exists():
        raise ArtifactError(f"{folder}: no such artifact folder")
    path = folder / MANIFEST_NAME
    if not path.is_file():
        raise ArtifactError(f"{path}: missing; {folder} is not an imlectl artifact")
    try:
        record = json.loads(path.read_text())
        manifest = Manifest(**record)
    except (json.JSONDecodeError, TypeError) as exc:
        raise ArtifactError(f"{path}: not a valid manifest ({exc})") from None
    wanted = (kind,) if isinstance(kind, str) else kind
    if wanted and manifest.kind not in wanted:
        raise ArtifactError(
            f"{folder}: expected an artifact of kind {' or '.join(wanted)!s}, found kind {manifest.kind!r}"
        )
    for name in manifest.files:
        if not (folder / name).is_file():
            raise ArtifactError(f"{folder / name}: listed in the manifest but missing")
    return manifest


def check_schema(folder: Path, manifest: Manifest, supported: int) -> None:
    """Refuse an artifact written with a schema this version cannot read."""
    if manifest.schema_version != supported:
        raise ArtifactError(
            f"{folder}: {manifest.kind} schema version {manifest.schema_version}, "
            f"this imlectl reads version {supported}"
        )
