"""How a planner's network runs: precision, graph, memory layout and device, validated once.

`imlectl eval`, `imlectl bench` and `imlectl serve` build one `Runtime` from their flags, the settings no flag
gives chosen by the rule of imlectl/models/fastest.py; the planners are built with it
(imlectl/planners/registry.py, imlectl/planners/locomotion.py) and every evaluation records it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import torch

from imlectl.config import check_layout
from imlectl.devices import DEVICES, device_description, resolve_device
from imlectl.errors import ConfigError
from imlectl.models.frozen import check_graph
from imlectl.models.precision import INT8, check_int8_runtime, check_precision

FLAGS_CHOSE: Final = "flags"  # Runtime.chosen_by of settings given, not chosen by the default rule


@dataclass(frozen=True)
class Runtime:
    """A network's runtime settings; ConfigError at construction for an unknown or inconsistent one."""

    dtype: str = "fp32"  # fp32, bf16, mixed or int8 (imlectl/models/precision.py; mixed time-major, int8 eager)
    graph: str = "eager"  # eager or compiled (imlectl/models/frozen.py)
    layout: str = "channels-first"  # channels-first, channels-last or time-major (imlectl/models/unet.py)
    device: str = "cpu"  # cpu or cuda (imlectl/devices.py)
    chosen_by: str = FLAGS_CHOSE  # who chose dtype, graph, layout: the flags (or caller), or "default rule: ..." & why

    def __post_init__(self) -> None:
        check_layout(self.layout)
        check_graph(self.graph)
        check_precision(self.dtype, self.layout)
        if self.device not in DEVICES:  # whether CUDA is usable is asked where the network moves (torch_device)
            raise ConfigError(f"unknown `runtime.device` {self.device!r}; known: {', '.join(DEVICES)}")
        if self.dtype == INT8:
            check_int8_runtime(self.graph, self.device)

    @property
    def torch_device(self) -> torch.device:
        """The torch.device; ConfigError when CUDA is asked for and cannot be used."""
        return resolve_device(self.device)

    def record(self) -> dict[str, str]:
        """What an evaluation's config records: the settings, the device as imlectl/devices.py describes it."""
        return {
            "dtype": self.dtype,
            "graph": self.graph,
            "layout": self.layout,
            "device": device_description(self.torch_device),
            "chosen_by": self.chosen_by,
        }


DEFAULT_RUNTIME: Final = Runtime()  # float32, eager, channels-first, on the CPU: what library callers get
