"""Training data resident in tensors: windows are gathered by index, never copied up front."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from imlectl.datasets.windows import WindowSet


@dataclass
class WindowTensors:
    """A WindowSet as tensors.

    `batch(idx)` returns (trajectories (B, H, D), conditions (B, C), weights (B,)): C = 2 * obs_dim (first and
    last observation) or obs_dim (the first alone, `conditioning` "start"). `returns(idx)`: their value targets.
    """

    rows: torch.Tensor  # (T, D)
    starts: torch.Tensor  # (N,)
    weights: torch.Tensor | None  # (N,)
    horizon: int
    observation_dim: int
    conditioning: str = "start-goal"
    window_returns: torch.Tensor | None = None  # (N,) discounted return-to-go of each window

    @classmethod
    def from_windows(cls, windows: WindowSet) -> WindowTensors:
        weights = None if windows.weights is None else torch.from_numpy(windows.weights)
        return cls(
            rows=torch.from_numpy(windows.trajectories),
            starts=torch.from_numpy(windows.starts),
            weights=weights,
            horizon=windows.horizon,
            observation_dim=windows.observation_dim,
            conditioning=windows.conditioning,
            window_returns=None if windows.returns is None else torch.from_numpy(windows.returns),
        )

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        offsets = self.starts[idx].unsqueeze(1) + torch.arange(self.horizon)
        traj = self.rows[offsets]
        obs = self.observation_dim
        start = traj[:, 0, :obs]
        cond = start if self.conditioning == "start" else torch.cat([start, traj[:, -1, :obs]], dim=1)
        weights = torch.ones(len(idx)) if self.weights is None else self.weights[idx]
        return traj, cond, weights

    def returns(self, idx: torch.Tensor) -> torch.Tensor:
        """The value targets (B,) of windows `idx`: each one's discounted return-to-go."""
        if self.window_returns is None:
            raise ValueError("these windows carry no returns")
        return self.window_returns[idx]
