"""Atomic writes under an output policy and a writer lock.

Policy (`check_output`, the one place every `--out` goes through): the output must be absent, an empty
folder, or an artifact of the same kind (its `manifest.json` says so), which is then replaced; it is never an
input of the same command, inside one or around one, never a file or a folder that is not an artifact. A
file output (`.onnx`, `.mcap`) must be absent or a file with the same suffix.

Writers hold `.NAME.lock` beside the output (fcntl, released when the process dies); a second writer refuses.
They build in a temporary sibling `.NAME.tmp-PID`, then rename it into place. A killed stage leaves either the
previous artifact or none, never half of one. Replacing a folder takes two renames (old -> `.NAME.previous`,
temporary -> final); a writer that dies between them leaves the backup, which the next writer restores
(`recover`) before it looks at the output. Readers never rename anything.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import glob
import json
import os
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

from imlectl.artifacts.registry import current_kind
from imlectl.errors import ArtifactError

MANIFEST_NAME = "manifest.json"

_TEMPORARY_ROLES = ("tmp", "scratch")  # `.NAME.ROLE-PID`: a writer's temporary artifact and its scratch folder
_held_locks: dict[Path, tuple[int, int]] = {}  # lock file -> (fd, depth): the locks this process holds


def backup_path(path: Path) -> Path:
    """Where a folder being replaced waits between the two renames."""
    return path.with_name(f".{path.name}.previous")


def lock_path(path: Path) -> Path:
    """The lock file of an output, beside it while a writer holds it (a killed writer's stays, harmless)."""
    return path.with_name(f".{path.name}.lock")


@contextlib.contextmanager
def writer_lock(path: Path) -> Iterator[None]:
    """Hold the writer lock of output `path` for the block; ArtifactError when another process holds it.

    Re-entrant within one process (a training run holds it while each checkpoint write takes it again). Creates
    the parent folder: check the output policy first.
    """
    path = Path(path)
    _make_parent(path)
    lock = lock_path(path).resolve()
    if lock in _held_locks:
        fd, depth = _held_locks[lock]
        _held_locks[lock] = (fd, depth + 1)
    else:
        _held_locks[lock] = (_acquire(lock, path), 1)
    try:
        yield
    finally:
        fd, depth = _held_locks[lock]
        if depth > 1:
            _held_locks[lock] = (fd, depth - 1)
        else:
            del _held_locks[lock]
            lock.unlink(missing_ok=True)  # before the release: a waiter on this inode sees it gone and retries
            os.close(fd)


def _acquire(lock: Path, path: Path) -> int:
    """An open descriptor of `lock` holding its exclusive flock; the file is the one at `lock` now."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            raise ArtifactError(
                f"{path}: another imlectl process is writing it (it holds {lock.name}); wait for it or choose "
                "another `out`"
            ) from None
        try:
            if os.stat(lock).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)  # the holder we waited behind removed this file: lock the new one


def recover(path: Path) -> None:
    """Restore a backup left by a write that died between its two renames; writers only, under the lock."""
    backup = backup_path(path)
    if backup.exists() and not path.exists():
        os.replace(backup, path)
    elif backup.exists():
        shutil.rmtree(backup, ignore_errors=True)


def clean_stale_temporaries(path: Path) -> None:
    """Remove `.NAME.tmp-PID` and `.NAME.scratch-PID` left by writers of `path` that were killed (PID gone)."""
    path = Path(path)
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*-*"):
        role, _, pid = tmp.name[len(path.name) + 2 :].rpartition("-")
        if role in _TEMPORARY_ROLES and pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def scratch_directory(path: Path) -> Iterator[Path]:
    """An empty scratch folder `.NAME.scratch-PID` beside output `path` for the block (hold `claim_output` first).

    Removed when the block exits; if the process is killed, the next writer of `path` removes it.
    """
    scratch = Path(path).with_name(f".{Path(path).name}.scratch-{os.getpid()}")
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir()
    try:
        yield scratch
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def check_output(path: Path, kind: str, inputs: Iterable[Path] = ()) -> None:
    """Refuse, with one ArtifactError line and nothing touched, an artifact folder `path` that must not be written.

    Allowed: absent, an empty folder, or an artifact of kind `kind` (replaced by the write), a legacy kind that
    maps to `kind` included (`registry.current_kind`).
    """
    path = Path(path)
    _check_placement(path, inputs)
    if not (path.exists() or path.is_symlink()):
        return
    if path.is_symlink() or not path.is_dir():
        raise ArtifactError(f"{path}: exists and is not an artifact folder; imlectl will not replace it")
    if not any(path.iterdir()):
        return
    manifest = path / MANIFEST_NAME
    if not manifest.is_file():
        raise ArtifactError(
            f"{path}: a folder that is not an imlectl artifact (no {MANIFEST_NAME}); imlectl will not replace it, "
            "choose another `out`"
        )
    try:
        record = json.loads(manifest.read_text())
        found = current_kind(record["kind"], record.get("config", {}))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ArtifactError(f"{manifest}: not a valid manifest ({exc}); imlectl will not replace {path}") from None
    if found != kind:
        raise ArtifactError(f"{path}: holds a {found!r} artifact, this command writes {kind!r}; choose another `out`")


def check_output_file(path: Path, suffix: str, inputs: Iterable[Path] = ()) -> None:
    """Refuse a file output `path` that must not be written: allowed absent, or a file whose name ends `suffix`."""
    path = Path(path)
    _check_placement(path, inputs)
    if path.suffix != suffix:
        raise ArtifactError(f"{path}: `out` must be a {suffix} file")
    if path.is_dir() or ((path.exists() or path.is_symlink()) and not path.is_file()):
        raise ArtifactError(f"{path}: exists and is not a {suffix} file; imlectl will not replace it")


@contextlib.contextmanager
def claim_output(path: Path, kind: str, inputs: Iterable[Path] = ()) -> Iterator[None]:
    """Own artifact folder `path` for the block: the policy (`check_output`), the writer lock, then the backup of a
    killed write restored (`recover`) and its stale temporaries removed, and the policy checked again."""
    path = Path(path)
    inputs = list(inputs)
    check_output(path, kind, inputs)
    with writer_lock(path):
        recover(path)
        clean_stale_temporaries(path)
        check_output(path, kind, inputs)
        yield


@contextlib.contextmanager
def atomic_directory(path: Path, kind: str, inputs: Iterable[Path] = ()) -> Iterator[Path]:
    """Yield an empty temporary folder that replaces `path` when the block exits without error.

    `kind` is the kind of artifact written and `inputs` the paths the command read (`claim_output`).
    """
    path = Path(path)
    with claim_output(path, kind, inputs):
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        _fsync_tree(tmp)
        backup = backup_path(path)
        if path.exists():
            os.replace(path, backup)
        os.replace(tmp, path)
        shutil.rmtree(backup, ignore_errors=True)


@contextlib.contextmanager
def atomic_file(path: Path, suffix: str, inputs: Iterable[Path] = ()) -> Iterator[Path]:
    """Yield a temporary file path that replaces `path` when the block exits without error (`check_output_file`)."""
    path = Path(path)
    inputs = list(inputs)
    check_output_file(path, suffix, inputs)
    with writer_lock(path):
        clean_stale_temporaries(path)
        check_output_file(path, suffix, inputs)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        try:
            yield tmp
            with open(tmp, "rb") as handle:
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)


def _check_placement(path: Path, inputs: Iterable[Path]) -> None:
    """Refuse `.`/`..`, a path under a file or in a read-only folder, and any overlap with an input."""
    if path.name in ("", ".", ".."):
        raise ArtifactError(f"`out` {path}: name the artifact to write, not {str(path)!r}")
    target = path.resolve()
    for source in inputs:
        source_path = Path(source).resolve()
        if target == source_path:
            raise ArtifactError(f"{path}: is an input of this command; choose another `out`")
        if source_path in target.parents:
            raise ArtifactError(f"{path}: is inside the input {source}; choose another `out`")
        if target in source_path.parents:
            raise ArtifactError(f"{path}: contains the input {source}; choose another `out`")
    existing = next(parent for parent in target.parents if parent.exists())
    if not existing.is_dir():
        raise ArtifactError(f"{path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ArtifactError(f"{path}: {existing} is not writable")


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArtifactError(f"{path}: cannot create its folder ({exc.strerror})") from None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _fsync_tree(root: Path) -> None:
    for file in root.rglob("*"):
        if file.is_file():
            with open(file, "rb") as handle:
                os.fsync(handle.fileno())
