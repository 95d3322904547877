"""Which torch device the planners' networks run on (`imlectl eval --device`, `imlectl bench --device`).

The networks move to the device; what surrounds them stays on the CPU: latents are drawn on the CPU from the
caller's seeded generator and copied over (so a seed gives the same latents on either device), and the
candidates come back to the CPU for the costs, MPPI and selection, which are small at these batch sizes.
Timing on CUDA needs `synchronize` at every split point, because kernels run asynchronously.
"""

from __future__ import annotations

from typing import Final

import torch

from imlectl.errors import ConfigError

DEVICES: Final = ("cpu", "cuda")


def resolve_device(name: str) -> torch.device:
    """The torch.device for a --device value; ConfigError when unknown or when CUDA cannot be used."""
    if name not in DEVICES:
        raise ConfigError(f"unknown `runtime.device` {name!r}; known: {', '.join(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"`runtime.device` cuda: torch {torch.__version__} sees no CUDA device (a CPU-only build, or no "
            "GPU/driver); install a CUDA build of torch on a machine with an NVIDIA GPU, or use `runtime.device` cpu"
        )
    return torch.device(name)


def synchronize(device: torch.device) -> None:
    """Wait for the device's queued work (a no-op on the CPU), so a clock read after it times that work."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def device_description(device: torch.device) -> str:
    """What a timing on `device` ran on: "cpu", or the GPU's name."""
    return torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
