"""Keep freed memory in the process heap (glibc `mallopt`), so that buffers freed and re-made every call do
not page-fault every call.

torch's CPU tensors come from malloc. By default glibc hands large freed blocks back to the kernel (chunks above
the mmap threshold are unmapped, and the heap's top is trimmed past the trim threshold), so a planner or a
training step that frees and re-allocates multi-megabyte activations on every call touches fresh, zeroed pages
on every call: for the locomotion generator, about 2,000 minor page faults per forward pass and a fifth of
its time (docs/benchmarks.md). PyTorch's CPU performance guides recommend an allocator such as jemalloc or tcmalloc
for this; those need a system library and LD_PRELOAD, while glibc's own `mallopt` needs nothing: raise the
mmap threshold to its maximum (32 MiB), and the trim threshold and top pad so that freed memory is reused.
The cost is memory the process keeps once it has used it. `IMLECTL_ALLOCATOR=system` leaves glibc's defaults
(the comparison in docs/benchmarks.md); on a C library other than glibc this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from functools import cache

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # glibc <malloc.h>
SETTINGS = {M_MMAP_THRESHOLD: 32 << 20, M_TRIM_THRESHOLD: 1 << 30, M_TOP_PAD: 64 << 20}  # bytes


@cache
def keep_freed_memory() -> bool:
    """Apply SETTINGS once per process; True when glibc took them, False when disabled or not glibc."""
    if os.environ.get("IMLECTL_ALLOCATOR", "") == "system":
        return False
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all(mallopt(option, value) == 1 for option, value in SETTINGS.items())
