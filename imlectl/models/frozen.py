"""A network's inference forward, eager or compiled by inductor with its weights frozen in, per input signature.

At the sizes a real-time planner runs (one Maze2D plan, 64 navigation proposals) the eager U-Net spends
much of its time in Python module calls and op dispatch, not arithmetic. `CompiledForward`
(`graph="compiled"`): `torch.compile` with the weights frozen in as constants, one graph per input signature,
the GroupNorm / FiLM / Mish chains fused into generated C++ loops and the kernels called from a C++ wrapper.
With the time-major layout it is the fastest setting at every batch size measured (docs/benchmarks.md), costs
20-80 s of compilation per signature on first use, and needs a C++ compiler; where one is found it is what
`eval`, `bench` and `serve` run by default (imlectl/models/fastest.py).

The frozen TorchScript graph (`graph="frozen"`, torch.jit.trace + torch.jit.freeze) is retired: torch 2.13
deprecates torch.jit, and neither of its torch.export successors is worth a graph choice of its own here
(docs/benchmarks.md, "Without TorchScript"). A C++ process loads an AOTInductor package of the generator
instead (imlectl/export/aoti.py).

The compiled graph is built from the weights as they are then, for fixed networks (planners wrap trained
ones): weights it transforms (permuted, cast, packed) are copies made once, the rest are shared, so build a
new forward after changing the module's weights.
"""

from __future__ import annotations

import os
import shutil
import types
from collections.abc import Callable
from typing import Final

import torch
from torch import nn

from imlectl.errors import ConfigError

GRAPHS: Final = ("eager", "compiled")  # how a planner runs its network (network_forward)
RETIRED_GRAPHS: Final = {"frozen": "the TorchScript graph; torch 2.13 deprecates torch.jit"}  # what each was
# inductor's settings for a network's inference graph: weights folded in as constants, and the calls between
# the generated kernels made from C++ instead of a Python wrapper (docs/benchmarks.md: -0.2 ms at Maze2D K 1,
# -0.9 ms a locomotion plan, for about 20 % more compilation)
COMPILE_OPTIONS: Final = {"freezing": True, "cpp_wrapper": True}


def check_graph(graph: str) -> None:
    """ConfigError for a graph that is not one of GRAPHS, saying what to use for a retired one."""
    if graph in RETIRED_GRAPHS:
        raise ConfigError(
            f"`runtime.graph` {graph} ({RETIRED_GRAPHS[graph]}) is retired; use compiled (needs a C++ compiler) "
            "or eager, or leave it unset for the fastest setting on this machine"
        )
    if graph not in GRAPHS:
        raise ConfigError(f"unknown `runtime.graph` {graph!r}; known: {', '.join(GRAPHS)}")


def network_forward(module: nn.Module, graph: str) -> Callable[..., torch.Tensor]:
    """`module`'s inference forward: the eager module, or compiled by inductor (CompiledForward)."""
    check_graph(graph)
    return CompiledForward(module) if graph == "compiled" else module.eval()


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
    """Calls `module(*inputs)` through `torch.compile` (inductor, weights frozen in), a graph per signature.

    Inductor folds only the parameters dynamo hands it as constants, and dynamo does so only while
    `torch._inductor.config.freezing` is set as it traces: `options={"freezing": True}` alone reaches inductor
    too late, leaving the weights graph inputs and e.g. every time-major weight permutation recomputed per call.
    So the call that compiles a signature runs with the setting on (the caller's no-grad or inference mode
    is what lets inductor freeze). Later calls of a compiled signature skip dynamo's guards
    (`skip_guard_eval_unsafe`: only the guards that tell this forward's graphs apart run), about 0.2-0.5 ms a
    call (docs/benchmarks.md). That is safe because each instance compiles its own code object, so its cache
    holds its own module's graphs only, one per signature it has met (dynamo caches graphs per code object: two
    networks of one class would otherwise share the cache of their `forward`).
    """

    def __init__(self, module: nn.Module):
        require_cpp_compiler('graph "compiled"')
        self.module = module.eval().requires_grad_(False)
        self._compiled = torch.compile(_own_code(self.module), dynamic=False, options=COMPILE_OPTIONS)
        self._signatures: set[tuple] = set()

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        key = _guarded_facts(inputs)
        if key in self._signatures:
            try:
                with torch.compiler.set_stance("default", skip_guard_eval_unsafe=True):
                    return self._compiled(*inputs)
            except RuntimeError as error:  # a guard these facts do not cover failed; nothing ran yet
                if "skip_guard_eval_unsafe" not in str(error):
                    raise
        from torch._inductor import config as inductor_config  # imported by torch.compile's first call anyway

        with inductor_config.patch(freezing=True):
            out = self._compiled(*inputs)
        self._signatures.add(key)
        return out


def _guarded_facts(inputs: tuple[torch.Tensor, ...]) -> tuple:
    """What dynamo's guards check of a call, as far as a graph choice depends on it: each input's shape,
    strides, dtype, device, autograd and inference flags, and the grad and inference modes."""
    tensors = tuple((t.shape, t.stride(), t.dtype, t.device, t.requires_grad, t.is_inference()) for t in inputs)
    return tensors, torch.is_grad_enabled(), torch.is_inference_mode_enabled()


def _own_code(module: nn.Module) -> Callable[..., torch.Tensor]:
    """A function calling `module` whose code object is its own, so dynamo's cache for it is too."""

    def forward(*inputs: torch.Tensor) -> torch.Tensor:
        return module(*inputs)

    code = forward.__code__.replace(co_name=f"compiled_forward_{id(module):x}")
    return types.FunctionType(code, forward.__globals__, code.co_name, forward.__defaults__, forward.__closure__)
