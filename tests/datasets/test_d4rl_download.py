"""Resumable, checksummed downloads from a real HTTP server on 127.0.0.1; `download_d4rl` end to end."""

from __future__ import annotations

import hashlib
import socket
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from imlectl.datasets.d4rl.download import download_d4rl, download_file, partial_path
from imlectl.datasets.d4rl.schema import read_raw_artifact
from imlectl.errors import ConfigError, DataError

FILE_NAME = "maze2d-umaze-sparse-v1.hdf5"
STEPS = 1000


class FileServer(ThreadingHTTPServer):
    """Serves `payload` at /FILE_NAME; records each request's Range header."""

    payload: bytes = b""
    honour_range: bool = True  # False: answer 200 with the whole file, as servers without range support do
    drop_after: int | None = None  # send only this many body bytes once, then close the connection
    etag: str | None = None  # sent as ETag; a Range whose If-Range differs gets the whole file (RFC 9110)
    ranges: list[str | None]
    if_ranges: list[str | None]


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    server: FileServer

    def do_GET(self) -> None:  # noqa: N802 (the http.server hook name)
        server = self.server
        requested = self.headers.get("Range")
        server.ranges.append(requested)
        server.if_ranges.append(self.headers.get("If-Range"))
        if requested and self.headers.get("If-Range") not in (None, server.etag):
            requested = None  # the file changed since the client's first response: send it whole
        if self.path != f"/{FILE_NAME}":
            self.send_error(404)
            return
        data, start = server.payload, 0
        if requested and server.honour_range:
            start = int(requested.removeprefix("bytes=").split("-")[0])
            if start >= len(data):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(data)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        if server.etag is not None:
            self.send_header("ETag", server.etag)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if server.drop_after is not None:
            body, server.drop_after = body[: server.drop_after], None
            self.close_connection = True
        self.wfile.write(body)

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (the http.server signature)
        """Keep the test output quiet."""


def _d4rl_bytes(path: Path) -> bytes:
    """A small valid D4RL-format HDF5 file (Maze2D-like), returned as bytes."""
    rng = np.random.default_rng(1)
    observations = rng.normal(size=(STEPS, 4)).astype(np.float32)
    with h5py.File(path, "w") as handle:
        handle["observations"] = observations
        handle["actions"] = rng.uniform(-1, 1, size=(STEPS, 2)).astype(np.float32)
        handle["rewards"] = rng.uniform(size=STEPS).astype(np.float32)
        handle["terminals"] = np.zeros(STEPS, dtype=bool)
        handle["timeouts"] = np.arange(STEPS) % 100 == 99
        handle["infos/goal"] = np.ones((STEPS, 2), dtype=np.float32)
        handle["infos/qpos"] = observations[:, :2]
        handle["infos/qvel"] = observations[:, 2:]
    return path.read_bytes()


@pytest.fixture
def server(tmp_path: Path) -> Iterator[FileServer]:
    httpd = FileServer(("127.0.0.1", 0), _Handler)
    httpd.payload = _d4rl_bytes(tmp_path / "source.hdf5")
    httpd.ranges = []
    httpd.if_ranges = []
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    yield httpd
    httpd.shutdown()
    httpd.server_close()
    thread.join()


def _url(server: FileServer, name: str = FILE_NAME) -> str:
    return f"http://127.0.0.1:{server.server_address[1]}/{name}"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_download_verifies_the_checksum_and_reports_progress(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / "cache" / FILE_NAME
    totals: list[int | None] = []
    chunks: list[int] = []
    result = download_file(
        _url(server),
        dest,
        sha256=_sha256(server.payload).upper(),
        progress=chunks.append,
        on_total=totals.append,
        chunk_size=4096,
    )
    assert result == dest and dest.read_bytes() == server.payload
    assert not partial_path(dest).exists()
    assert totals == [len(server.payload)] and sum(chunks) == len(server.payload) and len(chunks) > 1
    assert server.ranges == [None]


def test_wrong_checksum_leaves_neither_file_nor_part(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    with pytest.raises(DataError, match="sha256 mismatch, expected 0{64}, found") as caught:
        download_file(_url(server), dest, sha256="0" * 64)
    assert _url(server) in str(caught.value) and _sha256(server.payload) in str(caught.value)
    assert not dest.exists() and not partial_path(dest).exists()


def test_malformed_checksum_is_refused_before_any_request(server: FileServer, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="64 hex digits"):
        download_file(_url(server), tmp_path / FILE_NAME, sha256="abc")
    assert server.ranges == []


def test_http_404_is_one_line(server: FileServer, tmp_path: Path) -> None:
    url = _url(server, "missing.hdf5")
    with pytest.raises(DataError) as caught:
        download_file(url, tmp_path / "missing.hdf5")
    assert str(caught.value) == f"{url}: HTTP 404 Not Found"
    assert not (tmp_path / "missing.hdf5").exists()


def test_connection_refused_is_a_data_error(tmp_path: Path) -> None:
    with socket.socket() as probe:  # a port that was free a moment ago and has no listener now
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(DataError, match=f"127.0.0.1:{port}/x.hdf5: .*refused"):
        download_file(f"http://127.0.0.1:{port}/x.hdf5", tmp_path / "x.hdf5", timeout_s=5)


def test_resume_appends_to_an_existing_part(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    half = len(server.payload) // 2
    partial_path(dest).write_bytes(server.payload[:half])
    chunks: list[int] = []
    download_file(_url(server), dest, sha256=_sha256(server.payload), progress=chunks.append)
    assert server.ranges == [f"bytes={half}-"]
    assert chunks[0] == half and sum(chunks) == len(server.payload)
    assert _sha256(dest.read_bytes()) == _sha256(server.payload)


def test_dropped_connection_leaves_a_part_for_the_next_run(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    half = len(server.payload) // 2
    server.drop_after = half
    with pytest.raises(DataError, match=f"connection closed after {half} of {len(server.payload)} bytes"):
        download_file(_url(server), dest, chunk_size=4096)
    assert not dest.exists() and partial_path(dest).stat().st_size == half
    download_file(_url(server), dest, sha256=_sha256(server.payload))
    assert server.ranges == [None, f"bytes={half}-"]
    assert _sha256(dest.read_bytes()) == _sha256(server.payload)


def test_a_file_changed_on_the_server_is_downloaded_again_not_spliced(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    half = len(server.payload) // 2
    server.etag, server.drop_after = '"v1"', half
    with pytest.raises(DataError, match="connection closed"):
        download_file(_url(server), dest, chunk_size=4096)
    server.payload, server.etag = bytes(reversed(server.payload)), '"v2"'  # replaced on the server meanwhile
    download_file(_url(server), dest, sha256=_sha256(server.payload))
    assert server.ranges == [None, f"bytes={half}-"] and server.if_ranges == [None, '"v1"']
    assert dest.read_bytes() == server.payload and not list(tmp_path.glob("*.part*"))


def test_an_unchanged_file_resumes_with_if_range(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    half = len(server.payload) // 2
    server.etag, server.drop_after = '"v1"', half
    with pytest.raises(DataError, match="connection closed"):
        download_file(_url(server), dest, chunk_size=4096)
    chunks: list[int] = []
    download_file(_url(server), dest, sha256=_sha256(server.payload), progress=chunks.append)
    assert server.if_ranges == [None, '"v1"'] and chunks[0] == half  # resumed: only the second half sent
    assert dest.read_bytes() == server.payload


def test_ctrl_c_leaves_the_part_for_resume_and_no_dest(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME

    def interrupt(_: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        download_file(_url(server), dest, progress=interrupt, chunk_size=4096)
    assert not dest.exists() and partial_path(dest).stat().st_size == 4096
    download_file(_url(server), dest, sha256=_sha256(server.payload))
    assert server.ranges == [None, "bytes=4096-"]


def test_server_ignoring_the_range_restarts_from_zero(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    server.honour_range = False
    partial_path(dest).write_bytes(b"stale bytes from another file")
    download_file(_url(server), dest, sha256=_sha256(server.payload))
    assert dest.read_bytes() == server.payload


def test_a_complete_part_is_finished_on_416(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    partial_path(dest).write_bytes(server.payload)
    download_file(_url(server), dest, sha256=_sha256(server.payload))
    assert server.ranges == [f"bytes={len(server.payload)}-"]
    assert dest.read_bytes() == server.payload and not partial_path(dest).exists()


def test_a_part_longer_than_the_file_is_downloaded_again(server: FileServer, tmp_path: Path) -> None:
    dest = tmp_path / FILE_NAME
    partial_path(dest).write_bytes(server.payload + b"trailing garbage")
    download_file(_url(server), dest)
    assert server.ranges == [f"bytes={len(server.payload) + 16}-", None]
    assert dest.read_bytes() == server.payload


def test_download_d4rl_writes_a_raw_artifact_and_reuses_the_cache(server: FileServer, tmp_path: Path) -> None:
    url, digest = _url(server), _sha256(server.payload)
    out = download_d4rl("maze2d-umaze-v1", tmp_path / "raw", url=url, sha256=digest)
    manifest, arrays = read_raw_artifact(out)
    assert arrays["observations"].shape == (STEPS, 4) and arrays["actions"].shape == (STEPS, 2)
    assert manifest.stage == "data download d4rl"
    expected = {"env": "maze2d-umaze-v1", "source": url, "sha256": digest, "timeouts_in_file": True}
    assert manifest.config == expected
    assert manifest.inputs == [{"path": url, "sha256": digest}]
    assert (tmp_path / ".downloads" / FILE_NAME).read_bytes() == server.payload
    download_d4rl("maze2d-umaze-v1", tmp_path / "raw", url=url, sha256=digest)
    assert server.ranges == [None]


def test_cli_download_d4rl(server: FileServer, tmp_path: Path) -> None:
    from imlectl.cli import data_download as cli

    args = ["d4rl", "maze2d-umaze-v1", "--out", str(tmp_path / "raw"), "--url", _url(server)]
    result = CliRunner().invoke(cli.download_app, [*args, "--cache", str(tmp_path / "dl")])
    assert result.exit_code == 0, result.output
    assert f"{STEPS} steps, obs dim 4, act dim 2" in result.output
    assert (tmp_path / "dl" / FILE_NAME).is_file()


def test_a_cached_file_with_a_wrong_checksum_is_replaced(server: FileServer, tmp_path: Path) -> None:
    cached = tmp_path / "dl" / FILE_NAME
    cached.parent.mkdir()
    cached.write_bytes(b"an older, different file")
    url, digest = _url(server), _sha256(server.payload)
    download_d4rl("maze2d-umaze-v1", tmp_path / "raw", url=url, sha256=digest, cache_dir=cached.parent)
    assert cached.read_bytes() == server.payload and server.ranges == [None]


def _catalogue(tmp_path: Path, url: str, sha256: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A data folder whose catalogue names maze2d-umaze-v1 at `url` with `sha256`, selected by IMLECTL_DATA."""
    data = tmp_path / "data"
    data.mkdir(parents=True)
    entry = f'dataset = "d4rl"\nname = "maze2d-umaze-v1"\nurl = "{url}"\nsha256 = "{sha256}"\nlicence = "CC-BY-4.0"'
    (data / "sources.toml").write_text(f'schema = 1\n[dataset.d4rl]\nsource = "test"\n\n[[file]]\n{entry}\n')
    monkeypatch.setenv("IMLECTL_DATA", str(data))


def test_the_catalogue_gives_the_url_and_checksum(
    server: FileServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _catalogue(tmp_path, _url(server), _sha256(server.payload), monkeypatch)
    out = download_d4rl("maze2d-umaze-v1", tmp_path / "raw")
    manifest, _ = read_raw_artifact(out)
    assert manifest.config["source"] == _url(server) and manifest.config["sha256"] == _sha256(server.payload)
    _catalogue(tmp_path / "other", _url(server), "0" * 64, monkeypatch)
    with pytest.raises(DataError, match="sha256 mismatch, expected 0{64}"):
        download_d4rl("maze2d-umaze-v1", tmp_path / "again", cache_dir=tmp_path / "dl")
    assert not (tmp_path / "again").exists()
