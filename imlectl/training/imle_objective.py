"""Reward-weighted cIMLE, paper Algorithm 1.

Every `inner_steps` mini-batches a selection set S of `select_size` windows is drawn and each gets the
nearest of `num_candidates` latents (no gradient); the next `inner_steps` mini-batches are drawn from S with
their selected latents, jittered by N(0, latent_noise^2), and the loss is
`w_i * mean_{h,d} m_{h,d} (f(z_i*, c_i) - tau_i)^2` averaged over the mini-batch, where m is 1 except on the
first step's action, where it is `action_weight` (Diffuser's and the paper's code's loss weights).

The paper's code (kir-/mpc-imle, `staleness = 1`) selects anew for every mini-batch: `inner_steps = 1` and
`select_size = batch_size`, the presets' default. Larger `inner_steps` reuse a selection for that many
mini-batches: fewer selection forwards per step, fewer fresh windows.

Under data-parallel training (imlectl/training/distributed.py) every rank draws the whole selection set and
its candidate latents, searches the nearest latents of its own slice, and the ranks exchange the chosen latents;
each mini-batch is then drawn from the whole set, and a rank computes the loss of its slice.
"""

from __future__ import annotations

import torch

from imlectl.config import IMLEConfig
from imlectl.models.imle import IMLEGenerator, select_nearest_latents
from imlectl.training.data import WindowTensors
from imlectl.training.distributed import SINGLE_PROCESS, Shard
from imlectl.training.loss_weights import loss_element_weights
from imlectl.training.nav_data import NavWindowTensors


class CIMLEObjective:
    """`loss(batch, generator) -> (loss, metrics)` for the training loop. Selection state restarts on resume."""

    def __init__(
        self,
        model: IMLEGenerator,
        data: WindowTensors | NavWindowTensors,
        config: IMLEConfig,
        batch_size: int,
        shard: Shard = SINGLE_PROCESS,
    ):
        self.model = model
        self.shard = shard
        self.data = data
        self.config = config
        self.batch_size = batch_size
        self._selection: tuple[torch.Tensor, ...] | None = None
        self._select_distance = float("nan")
        self._element_weights = loss_element_weights(data, config.action_weight, "imle.action_weight")

    def _select(self, generator: torch.Generator, autocast: bool) -> None:
        idx = torch.randint(len(self.data), (self.config.select_size,), generator=generator)
        traj, cond, weights = self.data.batch(idx)
        count, per_item, model = self.config.select_size, self.config.num_candidates, self.model
        candidates = model.sample_latents(count * per_item, generator).view(count, per_item, model.latent_dim, -1)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            latents, dist = select_nearest_latents(model, *self.shard.take(cond, traj, candidates))
        latents, dist = self.shard.gather(latents.float()), self.shard.gather(dist.float())
        self._selection = (traj, cond, weights, latents)
        self._select_distance = float(dist.mean()) / traj[0].numel()

    def loss(
        self, batch: int, generator: torch.Generator, autocast: bool = False
    ) -> tuple[torch.Tensor, dict[str, float]]:
        if self._selection is None or batch % self.config.inner_steps == 0:
            self._select(generator, autocast)
        traj, cond, weights, latents = self._selection
        pick = torch.randperm(len(traj), generator=generator)[: self.batch_size]
        z = latents[pick]
        if self.config.latent_noise > 0:
            z = z + self.config.latent_noise * torch.randn(z.shape, generator=generator)
        pick, z = self.shard.take(pick, z)  # this rank's share of the mini-batch
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            pred = self.model(z, cond[pick])
        error = (pred.float() - traj[pick]).square()
        if self._element_weights is not None:
            error = error * self._element_weights
        per_item = error.mean(dim=(1, 2))
        loss = (weights[pick] * per_item).mean()
        return loss, {"loss": float(loss.detach()), "select_mse": self._select_distance}
