"""Conditions shared by groups of samples: a planning problem's K candidates share one condition."""

from __future__ import annotations

import torch


def per_sample(rows: torch.Tensor, batch: int) -> torch.Tensor:
    """Condition rows (B_c, ...) for B samples: each row serves B / B_c consecutive samples (B_c divides B).

    A planning problem's K candidates share one condition, so the condition's MLP and FiLM layers run once per
    problem and only their outputs are repeated.
    """
    if rows.shape[0] == batch:
        return rows
    if batch % rows.shape[0]:
        raise ValueError(f"{rows.shape[0]} condition rows do not divide a batch of {batch}")
    return rows.repeat_interleave(batch // rows.shape[0], dim=0)
