"""Reward-weighted cIMLE, paper Algorithm 1.

Every `inner_steps` mini-batches a selection set S of `select_size` windows is drawn and each gets the
nearest of `num_candidates` latents (no gradient); the next `inner_steps` mini-batches are drawn from S with
their selected latents, jittered by N(0, latent_noise^2), and the loss is
`w_i * mean_{h,d} m_{h,d} (f(z_i*, c_i) - tau_i)^2` averaged over the mini-batch, where m is 1 except on the
first step's action, where it is `action_weight` (Diffuser's and the paper's code's loss weights).

The paper's code (kir-/mpc-imle, `staleness = 1`) selects anew for every mini-batch: `inner_steps = 1` and
`select_size = batch_size`, the presets' default. Larger `inner_steps` reuse a selection for that many
mini-batches: fewer selection forwards per step, fewer fresh windows.

Adaptive IMLE (`imle.adaptive`, the paper's code's `ada_imle`, `IMLEModel.adaptive_generate_latent`) keeps a
latent and a threshold per window, the thresholds starting at infinity. For each mini-batch it measures each
window's distance to the output of its kept latent; a window whose distance is at most its threshold gets a new
latent (the nearest of `num_candidates` draws, jittered), the others keep theirs; every window's threshold becomes
`adaptive_threshold` times its distance now. A window is re-selected only once the model has come that much
closer to it. The loss is the one above, on the kept or new latents. The per-window state (window count x latent
size floats) is saved with each checkpoint, so a resumed run continues exactly.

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
    """`loss(batch, generator) -> (loss, metrics)` for the training loop. A selection set restarts on resume (a
    checkpoint falls on a selection boundary); adaptive IMLE's per-window state is saved and restored."""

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
        self._kept: dict[str, torch.Tensor] = {}  # adaptive IMLE: "latents" (N, latent_dim, H), "thresholds" (N,)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return dict(self._kept)

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if set(state) - {"latents", "thresholds"} or bool(state) != self.config.adaptive:
            raise ValueError(f"objective state {sorted(state)} does not fit imle.adaptive = {self.config.adaptive}")
        self._kept = dict(state)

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
        if self.config.adaptive:
            return self._adaptive_loss(generator, autocast)
        if self._selection is None or batch % self.config.inner_steps == 0:
            self._select(generator, autocast)
        traj, cond, weights, latents = self._selection
        pick = torch.randperm(len(traj), generator=generator)[: self.batch_size]
        z = latents[pick]
        if self.config.latent_noise > 0:
            z = z + self.config.latent_noise * torch.randn(z.shape, generator=generator)
        pick, z = self.shard.take(pick, z)  # this rank's share of the mini-batch
        loss = self._weighted_loss(z, cond[pick], traj[pick], weights[pick], autocast)
        return loss, {"loss": float(loss.detach()), "select_mse": self._select_distance}

    def _weighted_loss(
        self, z: torch.Tensor, cond: torch.Tensor, traj: torch.Tensor, weights: torch.Tensor, autocast: bool
    ) -> torch.Tensor:
        """mean_i w_i * mean_{h,d} m_{h,d} (f(z_i, c_i) - tau_i)^2 (module docstring)."""
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            pred = self.model(z, cond)
        error = (pred.float() - traj).square()
        if self._element_weights is not None:
            error = error * self._element_weights
        return (weights * error.mean(dim=(1, 2))).mean()

    def _adaptive_loss(self, generator: torch.Generator, autocast: bool) -> tuple[torch.Tensor, dict[str, float]]:
        """One mini-batch of adaptive IMLE (module docstring). Every draw is the whole mini-batch's, for fixed
        shapes (a compiled network) and ranks that agree; the distances are computed for every window."""
        model, count, per_item = self.model, self.batch_size, self.config.num_candidates
        if not self._kept:
            latents = model.sample_latents(len(self.data), generator).float()
            self._kept = {"latents": latents, "thresholds": torch.full((len(self.data),), float("inf"))}
        idx = torch.randint(len(self.data), (count,), generator=generator)
        traj, cond, weights = self.data.batch(idx)
        candidates = model.sample_latents(count * per_item, generator).view(count, per_item, model.latent_dim, -1)
        jitter = self.config.latent_noise * torch.randn(candidates[:, 0].shape, generator=generator)
        kept, thresholds = self._kept["latents"][idx], self._kept["thresholds"][idx]
        share = self.shard.take(traj, cond, weights, candidates, jitter, kept, thresholds)
        traj, cond, weights, candidates, jitter, kept, thresholds = share
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            distance = _distance(model(kept, cond), traj)
            renew = distance <= thresholds
            nearest, _ = select_nearest_latents(model, cond, traj, candidates)
            fresh = nearest.float() + jitter
            z = torch.where(renew[:, None, None], fresh, kept)
            distance = torch.where(renew, _distance(model(fresh, cond), traj), distance)
        all_z, all_distance = self.shard.gather(z), self.shard.gather(distance)
        self._kept["latents"][idx] = all_z
        self._kept["thresholds"][idx] = self.config.adaptive_threshold * all_distance
        loss = self._weighted_loss(z, cond, traj, weights, autocast)
        metrics = {"select_mse": float(all_distance.square().mean()) / traj[0].numel()}
        return loss, {"loss": float(loss.detach()), "renewed": self.shard.mean(float(renew.float().mean()))} | metrics


def _distance(output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The L2 distance (B,) between each output (B, H, D) and its target."""
    return (output.float() - target).flatten(1).norm(dim=1)
