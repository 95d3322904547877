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

`CompiledForward` is the third way (`graph="compiled"`): `torch.compile` with inductor's weight freezing,
one graph per input signature, fusing the GroupNorm / FiLM / Mish chains into generated C++ loops. It pays
in the channels-last layout at batch 64, most in bf16 (docs/benchmarks.md), costs 20-60 s of compilation per
signature on first use, and needs a C++ compiler.
"""

from __future__ import annotations

import os
import shutil
import warnings
from collections.abc import Callable

import torch
from torch import nn

from imlectl.errors import ConfigError

Signature = tuple[tuple[tuple[int, ...], torch.dtype], ...]
GRAPHS = ("frozen", "eager", "compiled")  # how a planner runs its network (network_forward)


def network_forward(module: nn.Module, graph: str) -> Callable[..., torch.Tensor]:
    """`module`'s inference forward as a frozen TorchScript graph, the eager module, or compiled by inductor."""
    if graph == "frozen":
        return FrozenForward(module)
    if graph == "compiled":
        return CompiledForward(module)
    if graph == "eager":
        return module.eval()
    raise ConfigError(f"unknown graph {graph!r}; known: {', '.join(GRAPHS)}")


def cpp_compiler() -> str | None:
    """The C++ compiler torch.compile's CPU backend would use ($CXX, else g++ or clang++ on PATH), or None."""
    return os.environ.get("CXX") or shutil.which("g++") or shutil.which("clang++")


def require_cpp_compiler(what: str) -> None:
    """ConfigError naming `what` when torch.compile would find no C++ compiler."""
    if cpp_compiler() is None:
        raise ConfigError(
            f"{what} needs a C++ compiler for torch.compile's CPU code (g++ or clang++ on PATH, or $CXX); "
            "install one or choose another setting"
        )


def compiled_function(function: Callable[..., torch.Tensor]) -> Callable[..., torch.Tensor]:
    """`function` through torch.compile (inductor): its elementwise chains fused into generated C++ loops.

    For a planner's tensor code around the network, e.g. the navigation cost over MPPI's 2,048 samples. Sizes
    are static (the fastest code) except those the caller marks with `torch._dynamo.maybe_mark_dynamic`, which
    one graph serves whatever their value (torch still specialises 0 and 1: callers pad those away).
    """
    require_cpp_compiler('graph "compiled"')
    return torch.compile(function)


class CompiledForward:
    """Calls `module(*inputs)` through `torch.compile` (inductor, weights frozen in), a graph per signature."""

    def __init__(self, module: nn.Module):
        require_cpp_compiler('graph "compiled"')
        self.module = module.eval().requires_grad_(False)
        self._compiled = torch.compile(self.module, dynamic=False, options={"freezing": True})

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self._compiled(*inputs)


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
