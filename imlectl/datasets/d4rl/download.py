"""Download D4RL HDF5 files: resumable, checksummed, atomic; then import them as raw artifacts.

HTTP goes through the standard library's `urllib.request`: one GET with an optional `Range` header and a
streamed body is all a resumable download needs, so no extra dependency (requests, httpx) is pulled in.

The bytes go to `<dest>.part` first. A run that is interrupted (Ctrl-C, a kill, a dropped connection)
leaves the `.part` behind, and the next run resumes it with `Range: bytes=N-` and `If-Range` with the ETag
(or Last-Modified) of the response that began it, kept in `<dest>.part.validator`: if the server's file
changed, the server sends the new file whole and the download starts again from zero instead of splicing two
files. Only a complete file that passed its checksum is renamed to `dest`, so `dest` is never partial or
corrupt.
"""

from __future__ import annotations

import http.client
import logging
import os
import re
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit

from imlectl.artifacts import file_sha256
from imlectl.datasets.d4rl.catalog import d4rl_sources, resolve
from imlectl.datasets.d4rl.importer import import_d4rl
from imlectl.errors import ConfigError, DataError

logger = logging.getLogger(__name__)

Progress = Callable[[int], None]  # receives the number of bytes since the last call
OnTotal = Callable[[int | None], None]  # receives the full size in bytes, None when the server omits it

_SHA256 = re.compile(r"[0-9a-f]{64}")
_CONTENT_RANGE = re.compile(r"bytes (\d+)-\d+/(\d+|\*)")


def partial_path(dest: Path) -> Path:
    """Where the bytes of `dest` accumulate until the download is complete."""
    return dest.with_name(dest.name + ".part")


def validator_path(part: Path) -> Path:
    """Where the ETag (or Last-Modified) of the response that began `part` is kept, for `If-Range`."""
    return part.with_name(part.name + ".validator")


def url_file_name(url: str) -> str:
    """The last path segment of a URL (the file name a download is cached under)."""
    name = PurePosixPath(unquote(urlsplit(url).path)).name
    if name in ("", ".", ".."):
        raise ConfigError(f"{url}: the URL names no file")
    return name


def download_file(
    url: str,
    dest: Path,
    *,
    sha256: str | None = None,
    progress: Progress | None = None,
    on_total: OnTotal | None = None,
    chunk_size: int = 1 << 20,
    timeout_s: float = 60.0,
) -> Path:
    """Download `url` to `dest`, resuming a `.part` left by an earlier run; return `dest`.

    `on_total` gets the file's full size once the server answers; `progress` first gets the bytes already
    on disk when resuming, then each chunk's size. With `sha256` the complete file is checked, and on a
    mismatch the download is deleted. Raises DataError with one line for HTTP, network and checksum errors.
    """
    expected = _check_sha256(sha256)
    dest = Path(dest)
    part = partial_path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    offset = part.stat().st_size if part.is_file() else 0
    if not _transfer(url, part, offset, progress, on_total, chunk_size, timeout_s):
        logger.warning("%s: %s does not match the server's file; downloading again", url, part)
        part.unlink()
        _transfer(url, part, 0, progress, on_total, chunk_size, timeout_s)
    if expected is not None:
        found = file_sha256(part)
        if found != expected:
            part.unlink()
            validator_path(part).unlink(missing_ok=True)
            raise DataError(f"{url}: sha256 mismatch, expected {expected}, found {found}; download deleted")
    _fsync(part)
    os.replace(part, dest)
    validator_path(part).unlink(missing_ok=True)
    _fsync_directory(dest.parent)
    return dest


def download_d4rl(
    name: str,
    out: Path,
    *,
    url: str | None = None,
    sha256: str | None = None,
    cache_dir: Path | None = None,
    progress: Progress | None = None,
    on_total: OnTotal | None = None,
) -> Path:
    """Download D4RL dataset `name` (from `url`, a mirror, if given) and import it as the raw artifact `out`.

    The URL and, where it records one, the sha256 come from data/sources.toml; `sha256` overrides it. The
    HDF5 file is kept in `cache_dir` (default `out.parent / ".downloads"`) under the URL's file name; a
    cached file is reused when it is complete and, with a sha256, matches the checksum.
    """
    source = resolve(name, url)
    if sha256 is None and url is None:
        sha256 = d4rl_sources()[name].sha256
    expected = _check_sha256(sha256)
    out = Path(out)
    file = Path(cache_dir or out.parent / ".downloads") / url_file_name(source)
    if file.is_file() and (expected is None or file_sha256(file) == expected):
        logger.info("%s: using the cached %s", source, file)
        size = file.stat().st_size
        if on_total is not None:
            on_total(size)
        if progress is not None:
            progress(size)
    else:
        file.unlink(missing_ok=True)
        download_file(source, file, sha256=expected, progress=progress, on_total=on_total)
    return import_d4rl(file, out, env=name, stage="data download d4rl", source=source)


def _check_sha256(sha256: str | None) -> str | None:
    if sha256 is None:
        return None
    digest = sha256.strip().lower()
    if not _SHA256.fullmatch(digest):
        raise ConfigError(f"sha256 must be 64 hex digits, got {sha256!r}")
    return digest


def _transfer(
    url: str,
    part: Path,
    offset: int,
    progress: Progress | None,
    on_total: OnTotal | None,
    chunk_size: int,
    timeout_s: float,
) -> bool:
    """Fetch `url` into `part` from byte `offset`; False when `part` does not match the server's file.

    A resumed request carries `If-Range` with the validator of the response that began `part`, so a server
    whose file changed since answers 200 with the whole new file, which then replaces `part`.
    """
    validator_file = validator_path(part)
    validator = validator_file.read_text() if offset and validator_file.is_file() else None
    headers = {"Range": f"bytes={offset}-"} if offset else {}
    if validator:
        headers["If-Range"] = validator
    request = urllib.request.Request(url, headers=headers)
    try:
        response = urllib.request.urlopen(request, timeout=timeout_s)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and offset:  # nothing after byte `offset`: the .part may already be complete
            total = _range_total(exc.headers.get("Content-Range", ""), "bytes */")
            exc.close()
            if total is not None and total != offset:
                return False
            _report(on_total, progress, offset, offset)
            return True
        exc.close()
        raise DataError(f"{url}: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
        raise DataError(f"{url}: {_reason(exc, timeout_s)}") from None
    with response:
        length = response.headers.get("Content-Length")
        length = int(length) if length and length.isdigit() else None
        if response.status == 206:
            match = _CONTENT_RANGE.fullmatch(response.headers.get("Content-Range", "").strip())
            if match is None or int(match.group(1)) != offset:
                return False
            if validator and validator.startswith('"') and response.headers.get("ETag", validator) != validator:
                return False  # a server that ignored If-Range: the bytes are of another file
            total = int(match.group(2)) if match.group(2) != "*" else None
            logger.info("%s: resuming at byte %d", url, offset)
        else:  # 200: a fresh download, or a server that ignored the Range header
            if offset:
                logger.info("%s: the server ignored the Range header; starting from zero", url)
            offset, total = 0, length
            _keep_validator(validator_file, response.headers)
        _report(on_total, progress, total, offset)
        received = _stream(
            url,
            response,
            part,
            append=offset > 0,
            progress=progress,
            chunk_size=chunk_size,
            timeout_s=timeout_s,
        )
    size = offset + received
    expected_size = total if total is not None else (offset + length if length is not None else None)
    if expected_size is not None and size != expected_size:
        raise DataError(
            f"{url}: connection closed after {size} of {expected_size} bytes; run again to resume from {part}"
        )
    return True


def _stream(
    url: str,
    response: http.client.HTTPResponse,
    part: Path,
    *,
    append: bool,
    progress: Progress | None,
    chunk_size: int,
    timeout_s: float,
) -> int:
    """Copy the response body into `part`; return the number of bytes written."""
    received = 0
    with open(part, "ab" if append else "wb") as handle:
        try:
            while chunk := response.read(chunk_size):
                handle.write(chunk)
                received += len(chunk)
                if progress is not None:
                    progress(len(chunk))
        except (OSError, http.client.HTTPException) as exc:
            raise DataError(
                f"{url}: {_reason(exc, timeout_s)} after {received} bytes; run again to resume from {part}"
            ) from None
    return received


def _keep_validator(file: Path, headers: http.client.HTTPMessage) -> None:
    """Record the response's strong ETag, else its Last-Modified, for a later `If-Range` (none: nothing kept)."""
    etag = headers.get("ETag", "")
    validator = etag if etag.startswith('"') else headers.get("Last-Modified", "")  # If-Range takes no weak ETag
    if validator:
        file.write_text(validator)
    else:
        file.unlink(missing_ok=True)


def _report(on_total: OnTotal | None, progress: Progress | None, total: int | None, done: int) -> None:
    if on_total is not None:
        on_total(total)
    if progress is not None and done:
        progress(done)


def _range_total(header: str, prefix: str) -> int | None:
    value = header.strip().removeprefix(prefix)
    return int(value) if header.strip().startswith(prefix) and value.isdigit() else None


def _reason(exc: BaseException, timeout_s: float) -> str:
    """A short phrase for a network error ("Connection refused", "timed out after 60 s")."""
    is_url_error = isinstance(exc, urllib.error.URLError) and not isinstance(exc, urllib.error.HTTPError)
    reason = exc.reason if is_url_error else exc
    if isinstance(reason, TimeoutError):
        return f"timed out after {timeout_s:g} s"
    if isinstance(reason, OSError) and reason.strerror:
        return reason.strerror
    return str(reason) or type(reason).__name__


def _fsync(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_directory(folder: Path) -> None:
    """Make the rename durable (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
