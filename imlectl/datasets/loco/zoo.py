"""RL Baselines3 Zoo model zips (SB3 SAC / TQC) -> the actor .npz files that `policy.load_actor` reads.

An SB3 model zip holds `policy.pth`, the policy's state dict saved with `torch.save`. It is read with
`torch.load(weights_only=True)`, which unpickles tensors and plain containers only (no arbitrary objects), and
the actor's eight tensors are kept under the .npz keys of `policy.WEIGHT_KEYS`. Downloads go through
`imlectl.datasets.d4rl.download.download_file` (atomic, SHA-256-checked); each .npz is written atomically.
"""

from __future__ import annotations

import io
import pickle
import re
import tempfile
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Final

import numpy as np

from imlectl.artifacts import atomic_file
from imlectl.datasets.loco.policy import POLICIES_DATASET, WEIGHT_KEYS, load_actor
from imlectl.datasets.sources import SourceFile, dataset
from imlectl.errors import ConfigError, DataError

POLICY_MEMBER: Final[str] = "policy.pth"


def _state_key(key: str) -> str:
    """The SB3 state-dict key of a .npz key: latent_pi_0_weight -> actor.latent_pi.0.weight."""
    module, kind = key.rsplit("_", 1)
    return f"actor.{module.replace('latent_pi_', 'latent_pi.')}.{kind}"


# .npz key -> the state-dict key of SB3's SAC / TQC actor.
STATE_KEYS: Final[dict[str, str]] = {key: _state_key(key) for key in WEIGHT_KEYS}
FileDone = Callable[[str], None]  # called with each .npz name once it is in place


def actor_from_sb3_zip(path: Path, source: str | None = None) -> dict[str, np.ndarray]:
    """The actor weights of an SB3 SAC / TQC model zip, as float32 arrays under the .npz keys.

    Raises DataError naming `source` (default: the file) when it is not a zip, has no policy.pth, holds
    anything but tensors and plain containers, or is not an actor with two hidden layers and a mean and
    log-std head (no gSDE).
    """
    path = Path(path)
    where = source or str(path)
    try:
        with zipfile.ZipFile(path) as archive:
            if POLICY_MEMBER not in archive.namelist():
                raise DataError(f"{where}: no {POLICY_MEMBER} inside (not an SB3 model zip)")
            payload = archive.read(POLICY_MEMBER)
    except (OSError, zipfile.BadZipFile):
        raise DataError(f"{where}: not a zip file (an SB3 model zip holds {POLICY_MEMBER})") from None
    state = _load_state_dict(where, payload)
    hidden = sorted({int(m.group(1)) for key in state if (m := re.fullmatch(r"actor\.latent_pi\.(\d+)\.weight", key))})
    if hidden and hidden != [0, 2]:
        raise DataError(f"{where}: the actor has {len(hidden)} hidden layer(s); imlectl's behaviour actor has 2")
    missing = [state_key for state_key in STATE_KEYS.values() if state_key not in state]
    if missing:
        raise DataError(
            f"{where}: {POLICY_MEMBER} lacks {', '.join(missing)} (an SB3 SAC or TQC actor without gSDE is needed)"
        )
    return {key: state[state_key].detach().cpu().numpy().astype(np.float32) for key, state_key in STATE_KEYS.items()}


def _load_state_dict(where: str, payload: bytes) -> Mapping[str, object]:
    import torch

    try:
        state = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{where}: {POLICY_MEMBER} is not a plain tensor state dict ({reason[:160]})") from None
    if not isinstance(state, Mapping) or not all(isinstance(value, torch.Tensor) for value in state.values()):
        raise DataError(f"{where}: {POLICY_MEMBER} is not a state dict of tensors")
    return state


def write_actor_npz(arrays: Mapping[str, np.ndarray], dest: Path) -> Path:
    """Write `arrays` as a policies .npz, checked by `load_actor` before it replaces `dest` atomically."""
    dest = Path(dest)
    with atomic_file(dest, ".npz") as tmp:
        with open(tmp, "wb") as handle:
            np.savez_compressed(handle, **{key: arrays[key] for key in WEIGHT_KEYS})
        load_actor(tmp)
    return dest


def convert_zip(zip_path: Path, dest: Path, source: str | None = None) -> Path:
    """Convert one SB3 model zip (downloaded from `source`, named in errors) into the policies .npz `dest`."""
    return write_actor_npz(actor_from_sb3_zip(zip_path, source), dest)


def catalogue_policies(names: Sequence[str] = ()) -> list[SourceFile]:
    """The policies entries of data/sources.toml, all or those named (`tqc_hopper` or `tqc_hopper.npz`)."""
    files = {file.name: file for file in dataset(POLICIES_DATASET).files}
    wanted = [name if name.endswith(".npz") else f"{name}.npz" for name in names]
    unknown = [name for name in wanted if name not in files]
    if unknown:
        known = ", ".join(name.removesuffix(".npz") for name in files)
        raise ConfigError(f"unknown policy {', '.join(unknown)}; the catalogue has {known} (or give `url`)")
    return [files[name] for name in wanted] if wanted else list(files.values())


def download_policies(
    files: Sequence[SourceFile], out: Path, *, progress: FileDone | None = None, timeout_s: float = 60.0
) -> list[Path]:
    """Download each entry's model zip (SHA-256-checked where the entry has one) and write `out/<name>`."""
    from imlectl.datasets.d4rl.download import download_file, url_file_name

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix=".zoo-download.tmp-", dir=out) as scratch:
        for index, file in enumerate(files):
            if not file.name.endswith(".npz"):
                raise ConfigError(f"policy file name must end in .npz, got {file.name!r}")
            zip_path = Path(scratch) / f"{index}-{url_file_name(file.url)}"
            download_file(file.url, zip_path, sha256=file.sha256, timeout_s=timeout_s)
            if file.size is not None and zip_path.stat().st_size != file.size:
                raise DataError(f"{file.url}: {zip_path.stat().st_size} bytes, the catalogue says {file.size}")
            written.append(convert_zip(zip_path, out / file.name, source=file.url))
            if progress is not None:
                progress(file.name)
    return written
