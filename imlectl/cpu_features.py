"""What this CPU does fast: whether bfloat16 is worth asking for, and how `train.precision=auto` resolves.

bfloat16 pays only on a CPU with bfloat16 instructions, AVX512-BF16 or AMX. oneDNN accepts bfloat16 on any
AVX-512 CPU, but without those instructions it converts to float32 and back around every product: a
locomotion plan (K 64, compiled time-major) took 638 ms in bf16 against 160 ms in float32 on an AVX-512
VNNI Xeon without them (docs/benchmarks.md, "A CPU with AVX-512 but no bfloat16 instructions"). On AVX2-only
laptops and servers (AMD Zen 1-3, most Intel client CPUs) oneDNN declines and torch falls back to its
reference convolution loops: a Maze2D umaze training step there is 11x slower in bf16 than in float32
(docs/benchmarks.md, "A CPU without bfloat16 kernels").
"""

from __future__ import annotations

import torch


def has_bf16_kernels() -> bool:
    """True where oneDNN runs bfloat16 convolutions and matrix products in this CPU's own bfloat16
    instructions (AVX512-BF16 or AMX), the only CPUs where bfloat16 is faster than float32 (module docstring)."""
    native = torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()
    return native and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def instruction_set() -> str:
    """The widest vector instruction set torch's CPU kernels use here, e.g. "AVX512" or "AVX2"."""
    return torch.backends.cpu.get_cpu_capability()


def auto_precision() -> str:
    """`train.precision=auto`: "bf16" where this CPU has bfloat16 kernels, else "fp32"."""
    return "bf16" if has_bf16_kernels() else "fp32"


def slow_bf16_warning(precision: str) -> str | None:
    """A one-line warning when `precision` ("bf16" or "mixed") asks for bfloat16 this CPU has no kernels for."""
    if precision not in ("bf16", "mixed") or has_bf16_kernels():
        return None
    return (
        f"this CPU ({instruction_set()}) has no bfloat16 kernels (no AVX512-BF16 or AMX), so {precision} runs "
        "emulated or on torch's reference loops, many times slower than fp32 here; use fp32 (or train.precision=auto)"
    )
