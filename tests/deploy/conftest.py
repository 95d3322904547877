"""Fixtures of the deploy tests (ONNX export, ONNX Runtime planners, int8 networks)."""

from __future__ import annotations

import sys

import pytest


@pytest.fixture
def without_onnxruntime(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make `import onnxruntime` (and its quantization package) fail as where the deploy extra is missing."""
    for module in ("onnxruntime", "onnxruntime.quantization"):
        monkeypatch.setitem(sys.modules, module, None)
