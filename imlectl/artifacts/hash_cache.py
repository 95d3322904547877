"""SHA-256 of artifact files, cached by file identity so that verifying a large file on every read is cheap.

The key is (device, inode, size, mtime_ns, ctime_ns): any write to the file, or replacing it, changes it, and
it survives the rename of the temporary folder into place, so the hashes a writer computes serve the readers.
The cache is a SQLite file in `$IMLECTL_CACHE_DIR` (default `$XDG_CACHE_HOME/imlectl`, else `~/.cache/imlectl`);
when it cannot be used the file is simply hashed.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sqlite3
from collections.abc import Iterator
from pathlib import Path

_CHUNK = 1 << 20


def cache_file() -> Path:
    """The SQLite file that holds the cached hashes."""
    if root := os.environ.get("IMLECTL_CACHE_DIR"):
        return Path(root) / "sha256.sqlite"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "imlectl" / "sha256.sqlite"


def hash_file(path: Path) -> str:
    """The hex SHA-256 of one file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def cached_sha256(path: Path) -> str:
    """The hex SHA-256 of a file, from the cache when the file is unchanged since it was last hashed."""
    key = _key(path)
    with _connect() as db:
        if db is not None:
            row = db.execute("SELECT sha256 FROM hashes WHERE key = ?", (key,)).fetchone()
            if row:
                return row[0]
    digest = hash_file(path)
    remember(path, digest, key)
    return digest


def remember(path: Path, digest: str, key: str | None = None) -> None:
    """Record `digest` as the hash of `path` as it is now (a writer calls this with the hash it computed)."""
    key = key or _key(path)
    with _connect() as db:
        if db is not None:
            db.execute("INSERT OR REPLACE INTO hashes (key, sha256) VALUES (?, ?)", (key, digest))


def _key(path: Path) -> str:
    st = os.stat(path)
    return f"{st.st_dev}:{st.st_ino}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}"


@contextlib.contextmanager
def _connect() -> Iterator[sqlite3.Connection | None]:
    """A connection to the cache, committed and closed on exit; None when the cache cannot be used."""
    db = _open()
    if db is None:
        yield None
        return
    try:
        with db:
            yield db
    except sqlite3.Error:
        pass  # a failing cache must not fail the read: the file is hashed instead
    finally:
        db.close()


def _open() -> sqlite3.Connection | None:
    try:
        file = cache_file()
        file.parent.mkdir(parents=True, exist_ok=True)
        db = sqlite3.connect(file, timeout=5)
    except (OSError, sqlite3.Error):
        return None
    try:
        db.execute("CREATE TABLE IF NOT EXISTS hashes (key TEXT PRIMARY KEY, sha256 TEXT NOT NULL)")
    except sqlite3.Error:
        db.close()
        return None
    return db
