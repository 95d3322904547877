"""Small statistics shared by evaluations and benchmarks."""

from __future__ import annotations

import numpy as np


def mean_and_stderr(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean (sample std / sqrt(n); 0 for a single value)."""
    values = np.asarray(values, dtype=np.float64)
    if len(values) < 2:
        return float(values.mean()), 0.0
    return float(values.mean()), float(values.std(ddof=1) / np.sqrt(len(values)))


def latency_summary(milliseconds: np.ndarray) -> dict[str, float]:
    """Median and 95th percentile of per-plan latencies."""
    ms = np.asarray(milliseconds, dtype=np.float64)
    return {"latency_median_ms": float(np.median(ms)), "latency_p95_ms": float(np.percentile(ms, 95))}
