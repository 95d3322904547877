"""The data folder (data/ beside the package, or IMLECTL_DATA) and its catalogue data/sources.toml."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from imlectl.artifacts import file_sha256
from imlectl.datasets.loco import load_actor
from imlectl.datasets.sources import DATA_ENV, data_dir, dataset, load_catalogue, local_folder
from imlectl.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]
GOOD_FILE = """
[[file]]
dataset = "demo"
name = "a.txt"
url = "https://example.org/a.txt"
sha256 = "{sha}"
size = 3
licence = "MIT"
"""


def test_the_checkout_data_folder_is_the_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(DATA_ENV, raising=False)
    assert data_dir() == REPO / "data"
    assert dataset("eth-ucy").folder == REPO / "data" / "eth_ucy"


def test_imlectl_data_overrides_and_a_missing_folder_says_what_to_set(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv(DATA_ENV, str(tmp_path))
    with pytest.raises(ConfigError, match=f"{DATA_ENV}=.*: no sources.toml there"):
        data_dir()
    (tmp_path / "sources.toml").write_text((REPO / "data" / "sources.toml").read_text())
    assert data_dir() == tmp_path and dataset("policies").folder == tmp_path.resolve() / "policies"
    with pytest.raises(ConfigError, match="no dataset 'atari'; it has eth-ucy, policies, d4rl"):
        dataset("atari")
    with pytest.raises(ConfigError, match="dataset 'd4rl' has no folder in the data folder"):
        local_folder(dataset("d4rl"))


def test_an_install_without_data_names_the_variable(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A wheel's package has no data/ beside it: the error says to set IMLECTL_DATA."""
    import imlectl.datasets.sources as sources

    package = tmp_path / "site-packages" / "imlectl" / "datasets"
    package.mkdir(parents=True)
    monkeypatch.delenv(DATA_ENV, raising=False)
    monkeypatch.setattr(sources, "__file__", str(package / "sources.py"))
    with pytest.raises(ConfigError, match=f"no data folder beside the imlectl package .*; set {DATA_ENV}"):
        data_dir()


def test_the_catalogue_lists_every_file_in_data(project_data: Path) -> None:
    catalogue = load_catalogue(project_data / "sources.toml")
    assert set(catalogue) == {"eth-ucy", "policies", "d4rl"} and catalogue["d4rl"].folder is None
    for entry in (catalogue["eth-ucy"], catalogue["policies"]):
        listed = {file.name for file in entry.files}
        assert listed == {path.name for path in entry.folder.iterdir() if path.name != "README.md"}
        assert all(file.licence and file.sha256 and file.size for file in entry.files)
    policies = catalogue["policies"]
    assert {file.licence for file in policies.files} == {"MIT"}
    assert all("DLR-RM/rl-trained-agents/" in file.url and file.url.endswith(".zip") for file in policies.files)
    hopper = load_actor(policies.folder / "tqc_hopper.npz")
    assert (hopper.obs_dim, hopper.act_dim) == (11, 3)  # Hopper-v4: 11 observations, 3 torques
    assert file_sha256(policies.folder / "tqc_hopper.npz").startswith("c204b191a80d7b69")
    listed = re.findall(r"^([0-9a-f]{64})  (\S+\.npz)$", (policies.folder / "README.md").read_text(), re.MULTILINE)
    assert sorted(name for _, name in listed) == sorted(file.name for file in policies.files)
    assert all(file_sha256(policies.folder / name) == digest for digest, name in listed)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("schema = 2\n", "schema must be 1, found 2"),
        ("schema = 1\n", r"no \[dataset.<name>\] tables"),
        ('schema = 1\n[dataset.demo]\nfolder = ""\nsource = "x"\n', "'folder' must be a non-empty string"),
        ('schema = 1\n[dataset.demo]\nfolder = "d"\n', "'source' must be a non-empty string"),
        ("schema = 1\n[dataset.demo]\nfolder = 'd'\nsource = 'x'\n" + GOOD_FILE.format(sha="AB"), "sha256 must be 64"),
        (
            "schema = 1\n[dataset.demo]\nfolder = 'd'\nsource = 'x'\n"
            + GOOD_FILE.format(sha="0" * 64).replace("https://example.org", "ftp://example.org"),
            r"\(a.txt\): url must be http",
        ),
        (
            "schema = 1\n[dataset.other]\nfolder = 'd'\nsource = 'x'\n" + GOOD_FILE.format(sha="0" * 64),
            r"dataset 'demo' has no \[dataset.demo\] table",
        ),
        ("schema = 1\n[dataset\n", "cannot read the catalogue"),
    ],
)
def test_bad_catalogues_fail_with_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "sources.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_catalogue(path)
