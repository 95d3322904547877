"""Row checks of the raw ETH/UCY files, and the checksums of the shared copy."""

from __future__ import annotations

from pathlib import Path

import pytest

from imlectl.artifacts import file_sha256
from imlectl.datasets.eth_ucy.raw import longest_track_s, parse_raw_file
from imlectl.datasets.eth_ucy.source import RAW_FILES, RAW_ROWS
from imlectl.errors import DataError


def test_shared_files_match_the_recorded_checksums_and_rows(shared_data: Path) -> None:
    folder = shared_data / "eth_ucy"
    for name, digest in RAW_FILES.items():
        assert file_sha256(folder / name) == digest
    rows = parse_raw_file(folder / "biwi_eth.txt")
    assert len(rows) == RAW_ROWS["biwi_eth.txt"] and rows[0, 0] == 780


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.txt"
    path.write_text(text)
    return path


def test_a_good_file_and_its_longest_track(tmp_path: Path) -> None:
    rows = parse_raw_file(_write(tmp_path, "10\t1.0\t0.5\t1.5\n20.0\t1.0\t0.6\t1.5\n30\t1\t0.7\t1.5\n20\t2\t0\t0\n"))
    assert rows.shape == (4, 4)
    assert longest_track_s(rows) == pytest.approx(0.8)  # track 1: two steps of 0.4 s


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0\t1\t0.5\t1.5\n10\t1\t0.5\n", "line 2: expected 4 tab-separated numbers"),
        ("0\t1\t0.5\tnan\n", "line 1: expected 4"),
        ("0 1 0.5 1.5\n", "line 1: expected 4"),
        ("0.5\t1\t0\t0\n", "line 1: frame and track ids must be integers"),
        ("0\t1\t0\t0\n15\t1\t0\t0\n", "grid of 10 frames"),
        ("0\t1\t0\t0\n0\t1\t1\t1\n", "two rows for the same frame"),
        ("0\t1\t0\t0\n30\t1\t1\t1\n", "track 1 has missing frames"),
        ("", "no rows"),
    ],
)
def test_rows_that_do_not_parse(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(DataError, match=message):
        parse_raw_file(_write(tmp_path, text))


@pytest.fixture
def http_folder(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    """Serve a folder over local HTTP and point the raw-file URLs at it; yields the folder to fill."""
    import functools
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    import imlectl.datasets.eth_ucy.raw as raw_module

    served = tmp_path / "served"
    served.mkdir()
    handler = functools.partial(SimpleHTTPRequestHandler, directory=str(served))
    handler.log_message = lambda *args: None  # type: ignore[attr-defined]
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    port = server.server_address[1]
    monkeypatch.setattr(raw_module, "source_url", lambda file: f"http://127.0.0.1:{port}/{file}")
    yield served
    server.shutdown()
    server.server_close()


def test_download_verifies_every_file(http_folder: Path, shared_data: Path, tmp_path: Path) -> None:
    import shutil

    from imlectl.artifacts import read_manifest
    from imlectl.datasets.eth_ucy.raw import download_eth_ucy

    for name in RAW_FILES:
        shutil.copyfile(shared_data / "eth_ucy" / name, http_folder / name)
    out = download_eth_ucy(tmp_path / "raw")
    assert read_manifest(out, "raw-eth-ucy").files == RAW_FILES
    with open(http_folder / "uni_examples.txt", "a") as handle:
        handle.write("1\n")
    with pytest.raises(DataError, match="uni_examples.txt: sha256 mismatch"):
        download_eth_ucy(tmp_path / "again")
    (http_folder / "biwi_eth.txt").unlink()
    with pytest.raises(DataError, match="biwi_eth.txt: HTTP 404"):
        download_eth_ucy(tmp_path / "again")
    assert not (tmp_path / "again").exists()
