"""A network's inference forward as frozen TorchScript graphs, one per input signature.

At the sizes a real-time planner runs (one Maze2D plan, 64 navigation proposals) the eager U-Net spends
most of its time in Python module calls and op dispatch, not arithmetic. `torch.jit.trace` records the
forward once per input signature (shapes and dtypes) and `torch.jit.freeze` inlines the weights as
constants; the frozen graph runs the same ops without the Python between them (docs/benchmarks.md: about
1.7x at batch 1). Tried and not taken: `torch.compile` (inductor), slower than the frozen graph at batch 1
here and a minute of compilation per shape; `torch.jit.optimize_for_inference`, no faster than `freeze`.
TorchScript is deprecated upstream (torch 2.13 warns); its warnings are silenced here, and a torch that drops
it will need `torch.export` instead.

The weights are copied into the graph when it is traced: a frozen forward does not see later changes to
the module (planners wrap trained, fixed networks).
"""

from __future__ import annotations

import warnings

import torch
from torch import nn

Signature = tuple[tuple[tuple[int, ...], torch.dtype], ...]


class FrozenForward:
    """Calls `module(*inputs)` through a frozen graph traced for the inputs' shapes and dtypes."""

    def __init__(self, module: nn.Module):
        self.module = module.eval()
        self._graphs: dict[Signature, torch.jit.ScriptModule] = {}

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        key = tuple((tuple(t.shape), t.dtype) for t in inputs)
        graph = self._graphs.get(key)
        if graph is None:
            graph = self._graphs[key] = _freeze(self.module, inputs)
        return graph(*inputs)


def _freeze(module: nn.Module, inputs: tuple[torch.Tensor, ...]) -> torch.jit.ScriptModule:
    with warnings.catch_warnings(), torch.no_grad():
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        return torch.jit.freeze(torch.jit.trace(module, inputs, check_trace=False).eval())
