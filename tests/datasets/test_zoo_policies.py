"""`imlectl data download policies`: SB3 model zips from a local HTTP server -> policies .npz files."""

from __future__ import annotations

import functools
import hashlib
import io
import threading
import zipfile
from collections.abc import Iterator
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from imlectl.cli import app, main
from imlectl.datasets.loco import load_actor
from imlectl.datasets.loco.zoo import actor_from_sb3_zip
from imlectl.errors import DataError

OBS, HIDDEN, ACT = 3, 4, 2


class QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (the http.server signature)
        """Keep the server's access log off stderr, where the CLI's one error line is checked."""


class NotATensor:
    """An object a weights-only load must refuse to build."""


def _state_dict(extra_layer: bool = False) -> dict[str, torch.Tensor]:
    """A tiny SB3 SAC policy state dict: the actor's eight tensors plus a critic tensor SB3 also saves."""
    generator = torch.Generator().manual_seed(0)
    shapes = {
        "actor.latent_pi.0.weight": (HIDDEN, OBS),
        "actor.latent_pi.0.bias": (HIDDEN,),
        "actor.latent_pi.2.weight": (HIDDEN, HIDDEN),
        "actor.latent_pi.2.bias": (HIDDEN,),
        "actor.mu.weight": (ACT, HIDDEN),
        "actor.mu.bias": (ACT,),
        "actor.log_std.weight": (ACT, HIDDEN),
        "actor.log_std.bias": (ACT,),
        "critic.qf0.0.weight": (HIDDEN, OBS + ACT),
    }
    if extra_layer:
        shapes["actor.latent_pi.4.weight"] = (HIDDEN, HIDDEN)
    return {key: torch.randn(shape, generator=generator) for key, shape in shapes.items()}


def _model_zip(path: Path, policy: object) -> Path:
    """An SB3-style model zip: a `data` JSON member and `policy.pth` saved by torch.save."""
    buffer = io.BytesIO()
    torch.save(policy, buffer)
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", '{"policy_class": "SACPolicy"}')
        archive.writestr("policy.pth", buffer.getvalue())
    return path


@pytest.fixture
def served(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Path, str]]:
    """A folder served on 127.0.0.1 and its base URL; IMLECTL_DATA points at a catalogue naming one zip in it."""
    folder = tmp_path / "served"
    folder.mkdir()
    handler = functools.partial(QuietHandler, directory=str(folder))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_address[1]}"
    zip_path = _model_zip(folder / "Tiny-v3.zip", _state_dict())
    data = tmp_path / "data"
    data.mkdir()
    (data / "sources.toml").write_text(
        f"""schema = 1
[dataset.policies]
folder = "policies"
source = "a test server"

[[file]]
dataset = "policies"
name = "sac_tiny.npz"
url = "{base}/Tiny-v3.zip"
sha256 = "{hashlib.sha256(zip_path.read_bytes()).hexdigest()}"
size = {zip_path.stat().st_size}
licence = "MIT"
"""
    )
    monkeypatch.setenv("IMLECTL_DATA", str(data))
    yield folder, base
    server.shutdown()
    server.server_close()


def _fail(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "Traceback" not in err and len(err.splitlines()) == 1
    return err


def test_download_converts_the_actor(served: tuple[Path, str], tmp_path: Path) -> None:
    out = tmp_path / "policies"
    result = CliRunner().invoke(app, ["data", "download", "policies", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(path.name for path in out.iterdir()) == ["sac_tiny.npz"]  # no zip or temporary left behind
    state = _state_dict()
    with np.load(out / "sac_tiny.npz") as npz:
        assert sorted(npz.files) == sorted(key.removeprefix("actor.").replace(".", "_") for key in list(state)[:8])
        np.testing.assert_array_equal(npz["latent_pi_2_weight"], state["actor.latent_pi.2.weight"].numpy())
        np.testing.assert_array_equal(npz["log_std_bias"], state["actor.log_std.bias"].numpy())
    actor = load_actor(out / "sac_tiny.npz")
    obs = np.array([0.5, -1.0, 2.0])
    w = {key: value.double().numpy() for key, value in state.items()}
    h = np.maximum(w["actor.latent_pi.0.weight"] @ obs + w["actor.latent_pi.0.bias"], 0.0)
    h = np.maximum(w["actor.latent_pi.2.weight"] @ h + w["actor.latent_pi.2.bias"], 0.0)
    expected = np.tanh(w["actor.mu.weight"] @ h + w["actor.mu.bias"])
    np.testing.assert_allclose(actor.deterministic(obs), expected, rtol=1e-6)


def test_a_changed_zip_fails_its_checksum_and_writes_nothing(
    served: tuple[Path, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder, _ = served
    _model_zip(folder / "Tiny-v3.zip", _state_dict(extra_layer=True))
    err = _fail(capsys, ["data", "download", "policies", "sac_tiny", "--out", str(tmp_path / "out")])
    assert "Tiny-v3.zip: sha256 mismatch" in err
    assert list((tmp_path / "out").iterdir()) == []


def test_url_mode_and_bad_zips(served: tuple[Path, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder, base = served
    out = tmp_path / "out"
    _model_zip(folder / "Deep-v3.zip", _state_dict(extra_layer=True))
    args = ["data", "download", "policies", "--out", str(out), "--url", f"{base}/Deep-v3.zip", "--name", "sac_d.npz"]
    assert f"{base}/Deep-v3.zip: the actor has 3 hidden layer(s)" in _fail(capsys, args)
    _model_zip(folder / "Pickled-v3.zip", {"actor.mu.weight": NotATensor()})
    args[-3:] = [f"{base}/Pickled-v3.zip", "--name", "sac_p.npz"]
    assert f"{base}/Pickled-v3.zip: policy.pth is not a plain tensor state dict" in _fail(capsys, args)
    (folder / "Text-v3.zip").write_text("not a zip")
    args[-3:] = [f"{base}/Text-v3.zip", "--name", "sac_t.npz"]
    assert "not a zip file" in _fail(capsys, args)
    args[-3:] = [f"{base}/Missing-v3.zip", "--name", "sac_m.npz"]
    assert "Missing-v3.zip: HTTP 404" in _fail(capsys, args)
    assert not out.exists() or list(out.iterdir()) == []
    assert "unknown policy tqc_ant.npz" in _fail(capsys, ["data", "download", "policies", "tqc_ant", "--out", str(out)])
    assert "--url needs --name" in _fail(capsys, args[:-2])


def test_a_zip_without_policy_pth(tmp_path: Path) -> None:
    path = tmp_path / "model.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", "{}")
    with pytest.raises(DataError, match="no policy.pth inside"):
        actor_from_sb3_zip(path)
    gsde = {key: value for key, value in _state_dict().items() if key != "actor.log_std.bias"}
    with pytest.raises(DataError, match="lacks actor.log_std.bias"):
        actor_from_sb3_zip(_model_zip(tmp_path / "gsde.zip", gsde))
