"""Augmentation of train windows (paper V-B: "augmentation by translation, rotation, smoothing").

Each train window is kept and gets `augment` copies. A copy rotates the whole scene (ego and neighbours
together) about the ego's current position by an angle drawn from U[0, 2 pi), translates it by a vector
from U[-t, t]^2, and with probability `smooth_prob` smooths the ego's path (history and future together)
with a Savitzky-Golay filter (scipy.signal.savgol_filter, mode "interp"); neighbours stay as recorded.
Rigid motions keep every distance, so only smoothing changes how close the ego comes to neighbours.

After smoothing, velocities are recomputed as backward differences of the smoothed positions (the first
history step copies the second's), so positions and velocities stay those of a single integrator.
Deviation: the paper gives no parameters; these ranges and the filter settings are ours (config.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from imlectl.datasets.eth_ucy.config import PrepareConfig
from imlectl.datasets.eth_ucy.extract import Windows


@dataclass(frozen=True)
class Transforms:
    """What made each window: (N,) arrays; the identity for originals."""

    source: np.ndarray  # int64 index of the original window in the un-augmented set
    copy: np.ndarray  # int64: 0 for the original, 1..augment for its copies
    rotation_rad: np.ndarray  # float64 rotation about the ego's current position
    translation: np.ndarray  # (N, 2) float64 metres
    smoothed: np.ndarray  # bool: the ego path was Savitzky-Golay smoothed

    def names(self) -> list[str]:
        """'none', 'rotate+translate' or 'rotate+translate+smooth' per window."""
        out = []
        for copy, smoothed in zip(self.copy, self.smoothed, strict=True):
            out.append("none" if copy == 0 else "rotate+translate" + ("+smooth" if smoothed else ""))
        return out


def rotation_matrices(angles: np.ndarray) -> np.ndarray:
    """(N,) angles -> (N, 2, 2) counter-clockwise rotations."""
    cos, sin = np.cos(angles), np.sin(angles)
    return np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)


def rigid_transform(windows: Windows, angles: np.ndarray, translations: np.ndarray) -> Windows:
    """Rotate every window's scene by `angles` (N,) about its ego's current position, then translate (N, 2)."""
    rotation = rotation_matrices(angles)
    centre = windows.ego_history[:, -1, :2]

    def move(states: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        extra = (slice(None),) + (None,) * (states.ndim - 3)  # broadcast over neighbour slots
        rot = rotation[extra]
        c, t = centre[extra][..., None, :], translations[extra][..., None, :]
        position = np.einsum("...ij,...tj->...ti", rot, states[..., :2] - c) + c + t
        velocity = np.einsum("...ij,...tj->...ti", rot, states[..., 2:])
        out = np.concatenate([position, velocity], -1)
        return out if mask is None else np.where(mask[..., None], out, 0.0)

    return replace(
        windows,
        ego_history=move(windows.ego_history, None),
        ego_future=move(windows.ego_future, None),
        neighbour_history=move(windows.neighbour_history, windows.neighbour_history_mask),
        neighbour_future=move(windows.neighbour_future, windows.neighbour_future_mask),
    )


def smooth_ego(windows: Windows, which: np.ndarray, window: int, polyorder: int, dt: float) -> Windows:
    """Savitzky-Golay smoothing of the ego path of the windows where `which` (N,) is True."""
    past = windows.ego_history.shape[1]
    states = np.concatenate([windows.ego_history, windows.ego_future], axis=1)  # (N, P+1+H, 4)
    length = states.shape[1]
    window = min(window, length if length % 2 else length - 1)
    if not which.any() or window <= polyorder:
        return windows
    from scipy.signal import savgol_filter  # here: scipy.signal takes ~1 s to import, and every nav command imports us

    positions = savgol_filter(states[which, :, :2], window, polyorder, axis=1, mode="interp")
    velocities = np.diff(positions, axis=1) / dt
    states[which] = np.concatenate([positions, np.concatenate([velocities[:, :1], velocities], axis=1)], -1)
    return replace(windows, ego_history=states[:, :past], ego_future=states[:, past:])


def augment_windows(windows: Windows, config: PrepareConfig, rng: np.random.Generator) -> tuple[Windows, Transforms]:
    """Each window followed by its `config.augment` transformed copies, and what made each."""
    count, copies = len(windows), config.augment + 1
    source = np.repeat(np.arange(count), copies)
    copy = np.tile(np.arange(copies), count)
    shape = (count, config.augment)
    angles = np.zeros((count, copies))
    translations = np.zeros((count, copies, 2))
    smoothed = np.zeros((count, copies), dtype=bool)
    angles[:, 1:] = rng.uniform(0.0, 2 * np.pi, size=shape)
    translations[:, 1:] = rng.uniform(-config.translate_m, config.translate_m, size=(*shape, 2))
    smoothed[:, 1:] = rng.random(shape) < config.smooth_prob
    transforms = Transforms(source, copy, angles.reshape(-1), translations.reshape(-1, 2), smoothed.reshape(-1))
    out = windows.take(source)
    out = smooth_ego(out, transforms.smoothed, config.smooth_window, config.smooth_polyorder, config.dt_s)
    out = rigid_transform(out, transforms.rotation_rad, transforms.translation)
    return out, transforms


def identity_transforms(count: int) -> Transforms:
    """The transforms of `count` un-augmented windows."""
    zeros = np.zeros(count, dtype=np.int64)
    return Transforms(np.arange(count), zeros, np.zeros(count), np.zeros((count, 2)), np.zeros(count, dtype=bool))
