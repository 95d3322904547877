"""imlectl/allocator.py: glibc keeps freed memory in the heap, so a buffer freed and made again reuses pages."""

import resource
import subprocess
import sys

import pytest

from imlectl.allocator import keep_freed_memory

# A fresh process makes buffers of 1..16 MiB (136 MiB in all), touching every page, frees them all, and does it
# again 30 times, as a network's forward does with its activations; it prints the minor page faults of that.
_CHURN = """
import resource, sys
from imlectl.allocator import keep_freed_memory
applied = keep_freed_memory()
import torch
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(30):
    buffers = [torch.ones(n << 17, dtype=torch.float64) for n in range(1, 17)]
    del buffers
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _churn(allocator: str) -> tuple[bool, int]:
    env = {"IMLECTL_ALLOCATOR": allocator, "OMP_NUM_THREADS": "1", "PATH": ""}
    out = subprocess.run([sys.executable, "-c", _CHURN], env=env, capture_output=True, text=True, check=True)
    applied, faults = out.stdout.split()
    return applied == "True", int(faults)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_buffers_are_reused_instead_of_faulted_in_again() -> None:
    applied, kept = _churn("keep")
    untouched, system = _churn("system")
    assert applied and not untouched
    pages = (136 << 20) // resource.getpagesize()
    assert system > 2 * pages  # glibc's defaults: the heap is trimmed and the pages fault in again
    assert kept < 1.5 * pages  # kept: they fault in once


def test_applied_once_per_process() -> None:
    assert keep_freed_memory() is keep_freed_memory()
