"""The conditional IMLE generator f_theta(z, c) and its nearest-latent search.

Paper: imle_gmpc.tex, sections III-B and IV (cIMLE, Li & Malik 2018 / Li et al. 2020). The latent has one
vector per time step, shape (latent_dim, H), and is the U-Net's input, as in the paper's code. A whole
batch of candidate trajectories comes out of one forward pass.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from imlectl.config import UNetConfig
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.unet import TemporalUNet


class IMLEGenerator(nn.Module):
    """f_theta(z, c): latents (B, latent_dim, H) and conditions (B_c, C) -> normalised trajectories (B, H, D).

    B_c divides B: each condition serves B / B_c consecutive latents (one planning problem's candidates).
    """

    def __init__(self, config: UNetConfig, horizon: int, transition_dim: int, condition_dim: int):
        super().__init__()
        self.latent_dim = config.latent_dim
        self.horizon = horizon
        self.transition_dim = transition_dim
        self.condition_dim = condition_dim
        self.unet = TemporalUNet(config, config.latent_dim, transition_dim, condition_dim)

    @classmethod
    def from_info(cls, info: CheckpointInfo) -> IMLEGenerator:
        """An untrained generator with the architecture a checkpoint describes."""
        return cls(info.run.model, info.run.task.horizon, info.transition_dim, info.condition_dim)

    def forward(self, z: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.unet(z, cond)

    def sample_latents(self, count: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Standard-normal latents (count, latent_dim, H), drawn in float32 on the CPU (so a seeded `generator`
        gives the same latents on any device) and moved to the weights' device and dtype."""
        weight = next(self.parameters())
        shape = (count, self.latent_dim, self.horizon)
        return torch.randn(shape, generator=generator).to(device=weight.device, dtype=weight.dtype)

    def generate(
        self,
        cond: torch.Tensor,
        num_samples: int,
        generator: torch.Generator | None = None,
        forward: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Candidates (B, K, H, D) for conditions (B, C), K = num_samples, in one forward pass.

        `forward` runs the network instead of the module itself (planners pass a FrozenForward of it).
        """
        batch = cond.shape[0]
        z = self.sample_latents(batch * num_samples, generator)
        out = (forward or self)(z, cond.to(device=z.device, dtype=z.dtype))  # each condition serves K samples
        return out.view(batch, num_samples, self.horizon, self.transition_dim)


@torch.no_grad()
def select_nearest_latents(
    model: IMLEGenerator, cond: torch.Tensor, target: torch.Tensor, candidates: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """For each item, the latent among its K `candidates` whose output is nearest the target (L2).

    cond (S, C), target (S, H, D), candidates (S, K, latent_dim, H) -> (latents (S, latent_dim, H), squared
    distances (S,)).
    """
    count, num_candidates = candidates.shape[:2]
    out = model(candidates.flatten(0, 1), cond)  # each item's condition serves its K candidates (TemporalUNet)
    out = out.view(count, num_candidates, *target.shape[1:]).float()
    dist = (out - target.unsqueeze(1)).square().flatten(2).sum(-1)  # (S, K)
    best = dist.argmin(dim=1)
    rows = torch.arange(count, device=cond.device)
    return candidates[rows, best], dist[rows, best]
