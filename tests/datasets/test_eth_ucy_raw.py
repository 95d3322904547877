"""Row checks of the raw ETH/UCY files, the copy in data/eth_ucy against its catalogue, and the download."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from imlectl.artifacts import file_sha256
from imlectl.datasets.eth_ucy.raw import longest_track_s, parse_raw_file
from imlectl.datasets.eth_ucy.source import RAW_NAMES, raw_sources
from imlectl.errors import DataError


def test_data_files_match_the_catalogue_and_their_readme(project_data: Path) -> None:
    folder = project_data / "eth_ucy"
    readme = dict(
        (name, digest)
        for digest, name in re.findall(r"^([0-9a-f]{64})  (\S+)$", (folder / "README.md").read_text(), re.MULTILINE)
    )
    sources = raw_sources()
    assert list(sources) == list(RAW_NAMES) and readme.keys() == set(RAW_NAMES)
    for name, file in sources.items():
        assert file_sha256(folder / name) == file.sha256 == readme[name]
        assert (folder / name).stat().st_size == file.size
        assert file.url.endswith(f"/experiments/pedestrians/raw/raw/all_data/{name}")
    assert sources["biwi_eth.txt"].sha256.startswith("cf8d3fd342a15f40")  # as published with Trajectron++
    rows = parse_raw_file(folder / "biwi_eth.txt")
    assert len(rows) == 5492 and rows[0, 0] == 780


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
def http_folder(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, project_data: Path):
    """Serve a folder over local HTTP and point the catalogue's ETH/UCY URLs at it; yields the folder to fill."""
    import functools
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    served = tmp_path / "served"
    served.mkdir()
    handler = functools.partial(SimpleHTTPRequestHandler, directory=str(served))
    handler.log_message = lambda *args: None  # type: ignore[attr-defined]
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    port = server.server_address[1]
    catalogue = (project_data / "sources.toml").read_text()
    base = re.search(r'url = "(https://raw\.githubusercontent\.com/StanfordASL/[^"]+)/biwi_eth\.txt"', catalogue)
    assert base is not None
    data = tmp_path / "data"
    data.mkdir()
    (data / "sources.toml").write_text(catalogue.replace(base.group(1), f"http://127.0.0.1:{port}"))
    monkeypatch.setenv("IMLECTL_DATA", str(data))
    yield served
    server.shutdown()
    server.server_close()


def test_download_verifies_every_file(http_folder: Path, project_data: Path, tmp_path: Path) -> None:
    import shutil

    from imlectl.artifacts import read_manifest
    from imlectl.datasets.eth_ucy.raw import download_eth_ucy

    for name in RAW_NAMES:
        shutil.copyfile(project_data / "eth_ucy" / name, http_folder / name)
    out = download_eth_ucy(tmp_path / "raw")
    manifest = read_manifest(out, "raw-eth-ucy")
    assert manifest.files == {name: file_sha256(project_data / "eth_ucy" / name) for name in RAW_NAMES}
    assert manifest.config["origin"].startswith("http://127.0.0.1:")
    with open(http_folder / "uni_examples.txt", "a") as handle:
        handle.write("1\n")
    with pytest.raises(DataError, match="uni_examples.txt: sha256 mismatch"):
        download_eth_ucy(tmp_path / "again")
    (http_folder / "biwi_eth.txt").unlink()
    with pytest.raises(DataError, match="biwi_eth.txt: HTTP 404"):
        download_eth_ucy(tmp_path / "again")
    assert not (tmp_path / "again").exists()
