"""Navigation training data: `eth-ucy-windows` (train split) -> tensors for the one training loop.

A window's trajectory is the ego's future single-integrator controls u_0..u_{H-1} (H, 2); positions follow by
p = p_0 + cumsum(dt u), ego-centric by translation only. Its condition is the `NavLayout` vector of
imlectl/models/nav_condition.py. Both trajectories and conditions are normalised per dimension to [-1, 1] with a
`LimitsNormalizer` fitted on the train split; the checkpoint stores both.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import torch

from imlectl.artifacts import read_table
from imlectl.datasets.eth_ucy.windows import read_nav_windows
from imlectl.datasets.normalization import LimitsNormalizer
from imlectl.errors import ConfigError, DataError
from imlectl.models.checkpoint import NavigationFacts
from imlectl.models.nav_condition import DEFAULT_HISTORY, DEFAULT_NEIGHBOURS, NavLayout, nav_condition

NAV_ENV: Final[str] = "eth-ucy"


@dataclass
class NavWindowTensors:
    """Normalised navigation windows; `batch(idx)` -> (controls (B, H, 2), conditions (B, C), weights (B,))."""

    trajectories: torch.Tensor  # (N, H, 2) normalised controls
    conditions: torch.Tensor  # (N, C) normalised
    weights: torch.Tensor  # (N,)
    layout: NavLayout
    normalizer: LimitsNormalizer  # over the 2 control dims
    condition_normalizer: LimitsNormalizer  # over the C condition dims
    observation_dim: int = 4  # the ego state (x, y, vx, vy) a planner observes

    def __len__(self) -> int:
        return int(self.trajectories.shape[0])

    def batch(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.trajectories[idx], self.conditions[idx], self.weights[idx]

    def checkpoint_facts(self) -> NavigationFacts:
        """The navigation facts a planner needs, for `CheckpointInfo.navigation`."""
        return NavigationFacts(self.layout, self.condition_normalizer)


def load_nav_tensors(
    data: Path,
    horizon: int,
    weights: Path | None = None,
    max_neighbours: int = DEFAULT_NEIGHBOURS,
    history: int = DEFAULT_HISTORY,
) -> NavWindowTensors:
    """Train-split tensors of an `eth-ucy-windows` artifact, with optional per-window weights (a `weights` artifact)."""
    arrays, index, config = read_nav_windows(data, "train")
    if int(config["horizon"]) != horizon:
        raise ConfigError(
            f"{data}: windows have horizon {config['horizon']}, the preset needs {horizon}; "
            f"re-run `imlectl data prepare eth-ucy` with `horizon` {horizon}"
        )
    history = min(history, int(config["history"]))
    layout = NavLayout(horizon=horizon, dt_s=float(config["dt_s"]), max_neighbours=max_neighbours, history=history)
    state = arrays["ego/state"]
    cond = nav_condition(
        layout,
        state,
        arrays["ego/goal"],
        arrays["neighbours/history"][:, :, -1],
        arrays["neighbours/mask"].astype(bool),
        arrays["ego/history"],
    )
    controls = arrays["ego/controls"].astype(np.float32)
    traj_norm = LimitsNormalizer.fit(controls.reshape(-1, 2))
    cond_norm = LimitsNormalizer.fit(cond)
    weight = np.ones(len(index), np.float32)
    if weights is not None:
        table = read_table(Path(weights) / "weights.parquet", required=("window_id", "weight")).to_pandas()
        lookup = dict(zip(table.window_id.to_numpy(), table.weight.to_numpy(), strict=True))
        missing = [int(i) for i in index.window_id if i not in lookup]
        if missing:
            raise DataError(f"{weights}: no weight for {len(missing)} train window(s) of {data} (first {missing[0]})")
        weight = np.array([lookup[i] for i in index.window_id], np.float32)
    return NavWindowTensors(
        trajectories=torch.from_numpy(traj_norm.normalize(controls)),
        conditions=torch.from_numpy(cond_norm.normalize(cond)),
        weights=torch.from_numpy(weight),
        layout=layout,
        normalizer=traj_norm,
        condition_normalizer=cond_norm,
    )
