"""Per-dimension limits normaliser (Diffuser's LimitsNormalizer): maps each dimension's [min, max] to [-1, 1]."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

_EPS = 1e-6


@dataclass(frozen=True)
class LimitsNormalizer:
    """x_n = 2 (x - low) / (high - low) - 1, per dimension; constant dimensions map to 0."""

    low: np.ndarray  # (D,)
    high: np.ndarray  # (D,)

    @classmethod
    def fit(cls, data: np.ndarray) -> LimitsNormalizer:
        """Fit on (N, D) data."""
        return cls(low=data.min(axis=0).astype(np.float32), high=data.max(axis=0).astype(np.float32))

    def _scale(self) -> np.ndarray:
        return np.maximum(self.high - self.low, _EPS)

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """(..., D) raw -> normalised."""
        return (2.0 * (x - self.low) / self._scale() - 1.0).astype(np.float32)

    def unnormalize(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """(..., D) normalised -> raw; works on numpy arrays and torch tensors."""
        if isinstance(x, torch.Tensor):
            low = torch.as_tensor(self.low, dtype=x.dtype, device=x.device)
            scale = torch.as_tensor(self._scale(), dtype=x.dtype, device=x.device)
            return (x + 1.0) * 0.5 * scale + low
        return ((x + 1.0) * 0.5 * self._scale() + self.low).astype(np.float32)

    def sliced(self, start: int, stop: int) -> LimitsNormalizer:
        """The normaliser of dimensions [start, stop)."""
        return LimitsNormalizer(self.low[start:stop], self.high[start:stop])
