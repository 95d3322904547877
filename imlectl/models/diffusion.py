"""The diffusion family's trajectory denoiser, and start/goal inpainting.

Follows Diffuser (janner2022diffuser; `diffuser/models/temporal.py::TemporalUnet`,
`diffuser/models/helpers.py::SinusoidalPosEmb, apply_conditioning`): a temporal U-Net over the trajectory
(B, H, D) with a sinusoidal embedding of the diffusion step; Maze2D is conditioned by inpainting, i.e.
`x[:, 0, :O] = start` and `x[:, -1, :O] = goal` after every denoising step (Diffuser's `apply_conditioning`).
The U-Net is the IMLE generator's (`imlectl.models.unet`), so both families share one architecture
(paper section V: "we use the same UNet architecture").

Deviations from Diffuser:
- The step embedding enters every residual block through FiLM (`gamma * x + beta`, from the U-Net's condition
  encoder), where Diffuser adds a per-channel bias after the first convolution of each block.
- With `film_condition` the (start, goal) condition is concatenated with the step embedding before the FiLM
  encoder, for context that cannot be inpainted (navigation); Diffuser Maze2D uses inpainting only.
- The transition is (observation, action), Diffuser's is (action, observation): only the index of the
  inpainted entries changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from imlectl.config import UNetConfig
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.unet import TemporalUNet


class SinusoidalEmbedding(nn.Module):
    """Transformer-style sinusoidal embedding of a scalar time: (B,) -> (B, dim), as Diffuser's SinusoidalPosEmb."""

    def __init__(self, dim: int):
        super().__init__()
        if dim < 4 or dim % 2:
            raise ValueError(f"the time embedding needs an even dim >= 4, got {dim}")
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        # Always float32, also in a bfloat16 network: sin(1000 f) needs more than bfloat16's 8 mantissa bits.
        half = self.dim // 2
        frequencies = torch.exp(-math.log(10_000) * torch.arange(half, device=t.device) / (half - 1))
        angles = t.float()[:, None] * frequencies[None, :]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class TimeConditionedUNet(nn.Module):
    """A temporal U-Net of x (B, H, D), time t (B,) and condition c (B, C) -> (B, H, D).

    The FiLM encoder's input is `[sinusoid(time_scale * t), c]` (c only with `film_condition`).
    """

    def __init__(
        self,
        config: UNetConfig,
        transition_dim: int,
        condition_dim: int,
        film_condition: bool = False,
        time_scale: float = 1.0,
    ):
        super().__init__()
        self.transition_dim = transition_dim
        self.condition_dim = condition_dim
        self.film_condition = film_condition
        self.time_scale = time_scale
        self.time_embedding = SinusoidalEmbedding(config.base_dim)  # Diffuser: time_dim = dim
        cond_in = config.base_dim + (condition_dim if film_condition else 0)
        self.unet = TemporalUNet(config, transition_dim, transition_dim, cond_in)

    def forward(self, x: torch.Tensor, t: torch.Tensor | float, cond: torch.Tensor | None = None) -> torch.Tensor:
        batch = x.shape[0]
        t = torch.as_tensor(t, device=x.device)
        t = t.expand(batch) if t.dim() == 0 else t
        emb = self.time_embedding(self.time_scale * t).to(x.dtype)
        if self.film_condition:
            if cond is None:
                raise ValueError("this network was built with film_condition and needs a condition (B, C)")
            emb = torch.cat([emb, cond.to(x.dtype)], dim=1)
        return self.unet(x.transpose(1, 2), emb)


class TemporalDenoiser(TimeConditionedUNet):
    """Diffuser's denoiser: noisy trajectory x_t (B, H, D), step t (B,) ints -> x0 or epsilon (B, H, D)."""

    @classmethod
    def from_info(cls, info: CheckpointInfo) -> TemporalDenoiser:
        """An untrained denoiser with the architecture a checkpoint describes."""
        return cls(info.run.model, info.transition_dim, info.condition_dim, info.run.diffusion.film_condition)


@dataclass(frozen=True)
class Inpainting:
    """Known entries of a trajectory: where `mask` (1, H, D) is True, x takes `values` (B, H, D)."""

    values: torch.Tensor
    mask: torch.Tensor

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, H, D) with the known entries written in (a new tensor)."""
        return torch.where(self.mask, self.values.to(x.dtype), x)


def endpoint_inpainting(start: torch.Tensor, goal: torch.Tensor, horizon: int, transition_dim: int) -> Inpainting:
    """Pin the first observation to `start` and the last to `goal`, both (B, O) in normalised units."""
    batch, obs = start.shape
    values = torch.zeros(batch, horizon, transition_dim, dtype=start.dtype, device=start.device)
    values[:, 0, :obs] = start
    values[:, -1, :obs] = goal
    mask = torch.zeros(1, horizon, transition_dim, dtype=torch.bool, device=start.device)
    mask[:, 0, :obs] = True
    mask[:, -1, :obs] = True
    return Inpainting(values, mask)


def start_inpainting(start: torch.Tensor, horizon: int, transition_dim: int) -> Inpainting:
    """Pin the first observation to `start` (B, O), normalised (Diffuser's locomotion apply_conditioning)."""
    batch, obs = start.shape
    values = torch.zeros(batch, horizon, transition_dim, dtype=start.dtype, device=start.device)
    values[:, 0, :obs] = start
    mask = torch.zeros(1, horizon, transition_dim, dtype=torch.bool, device=start.device)
    mask[:, 0, :obs] = True
    return Inpainting(values, mask)


def condition_inpainting(cond: torch.Tensor, observation_dim: int, horizon: int, transition_dim: int) -> Inpainting:
    """The inpainting of a window condition (B, C): the start alone (C = O, locomotion) or start and goal (C = 2 O)."""
    if cond.shape[1] == observation_dim:
        return start_inpainting(cond, horizon, transition_dim)
    return endpoint_inpainting(cond[:, :observation_dim], cond[:, observation_dim:], horizon, transition_dim)
