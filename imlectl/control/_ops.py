"""The few array operations whose numpy and torch spellings differ; everything else is plain arithmetic.

torch is never imported here: a tensor is recognised by its type's module, so numpy-only callers stay light.
"""

from __future__ import annotations

from typing import Any

Array = Any  # a numpy.ndarray or a torch.Tensor


def is_torch(x: Array) -> bool:
    """True for a torch.Tensor."""
    return type(x).__module__.split(".")[0] == "torch"


def where(mask: Array, a: Array, b: float | Array) -> Array:
    """Elementwise `a if mask else b`."""
    if is_torch(a):
        import torch

        return torch.where(mask, a, b)
    import numpy as np

    return np.where(mask, a, b)


def negative_part(x: Array) -> Array:
    """min(x, 0) elementwise."""
    return x.clamp(max=0.0) if is_torch(x) else x.clip(max=0.0)


def sort_last_but_one(x: Array) -> Array:
    """Sort ascending along axis -2."""
    if is_torch(x):
        return x.sort(dim=-2).values
    import numpy as np

    return np.sort(x, axis=-2)


def amin(x: Array, axes: tuple[int, ...]) -> Array:
    """Minimum over `axes`; +inf where those axes are empty."""
    if is_torch(x):
        import torch

        if any(x.shape[a] == 0 for a in axes):
            shape = [n for i, n in enumerate(x.shape) if i - x.ndim not in axes and i not in axes]
            return torch.full(shape, float("inf"), dtype=x.dtype, device=x.device)
        return x.amin(dim=axes)
    import numpy as np

    return np.min(x, axis=axes, initial=np.inf)


def time_steps(like: Array, horizon: int, dt: float) -> Array:
    """(horizon,) array [dt, 2 dt, ..., horizon dt] of `like`'s dtype (and device)."""
    if is_torch(like):
        import torch

        return torch.arange(1, horizon + 1, dtype=like.dtype, device=like.device) * dt
    import numpy as np

    return np.arange(1, horizon + 1, dtype=like.dtype) * dt
