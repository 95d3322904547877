"""Samplers (diffusers-style schedulers) for the diffusion and flow-matching baselines; they hold no weights.

Each owns a noise schedule and an update rule, never a network (STYLE.md item 3, after diffusers'
`DDPMScheduler`, `DDIMScheduler` and `FlowMatchEulerDiscreteScheduler`):
`set_timesteps(n, device=None)` fills `.timesteps`; `step(model_output, t, x, generator=None) ->
StepOutput(prev_sample, pred_x0)`; `add_noise(x0, noise, t)` builds the training input. A planner's loop is

    sampler.set_timesteps(n)
    for t in sampler.timesteps:
        x = sampler.step(model(x, t, cond), t, x).prev_sample

(`FlowEulerSampler.step` takes the step index i instead of t; see there).

References: DDPM (Ho et al. 2020, eq. 4, 6, 7) with Diffuser's cosine schedule and clipped posterior
(janner2022diffuser, `diffuser/models/helpers.py::cosine_beta_schedule`, `diffuser/models/diffusion.py`);
DDIM (Song et al. 2021, eq. 12); conditional flow matching (Lipman et al. 2023, eq. 20-23) with the
paper's Euler schedule (imle_gmpc.tex, appendix planning table).

Deviations: with fewer sampling steps than training steps, DDPM and DDIM use "trailing" timestep spacing
(Lin et al. 2024) so that sampling starts at t = T - 1, where x is pure noise; with all steps this is
Diffuser's loop exactly. Flow time runs from tau = 0 (noise) to tau = 1 (data), as the paper's schedule does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from imlectl.config import PAPER_TAU_SCHEDULE, DiffusionConfig, FlowConfig, is_tau_schedule

BETA_SCHEDULES = ("cosine", "linear")
PREDICTION_TYPES = ("sample", "epsilon")


@dataclass(frozen=True)
class StepOutput:
    """One sampler step: the next sample and the sampler's current estimate of the clean sample."""

    prev_sample: torch.Tensor  # (B, H, D) x at the next (less noisy) time
    pred_x0: torch.Tensor  # (B, H, D) estimate of the clean trajectory (the data end of the path)


def beta_schedule(name: str, num_train_steps: int) -> torch.Tensor:
    """Per-step noise variances beta_1..beta_T, float64 (T,).

    "cosine": Nichol & Dhariwal 2021 with s = 0.008, betas clipped to 0.999, as Diffuser;
    "linear": Ho et al. 2020, 1e-4 to 0.02 scaled to T steps (diffusers' rule).
    """
    if name == "cosine":
        x = np.linspace(0, num_train_steps + 1, num_train_steps + 1)
        alphas_cumprod = np.cos(((x / (num_train_steps + 1)) + 0.008) / 1.008 * np.pi * 0.5) ** 2
        alphas_cumprod = alphas_cumprod / alphas_cumprod[0]
        betas = np.clip(1 - alphas_cumprod[1:] / alphas_cumprod[:-1], 0.0, 0.999)
        return torch.from_numpy(betas)
    if name == "linear":
        scale = 1000 / num_train_steps
        return torch.linspace(scale * 1e-4, scale * 0.02, num_train_steps, dtype=torch.float64)
    raise ValueError(f"unknown beta schedule {name!r}; known: {', '.join(BETA_SCHEDULES)}")


def _per_item(values: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Broadcast (B,) or () schedule values against x (B, ...)."""
    values = values.to(device=like.device, dtype=like.dtype)
    return values.reshape(-1, *([1] * (like.dim() - 1))) if values.dim() else values


class _GaussianSampler:
    """The DDPM schedule shared by DDPM and DDIM: betas, cumulative alphas, `add_noise`, `set_timesteps`."""

    def __init__(
        self,
        num_train_steps: int,
        beta_schedule_name: str = "cosine",
        prediction_type: str = "sample",
        clip_sample: bool = True,
    ):
        if num_train_steps <= 0:
            raise ValueError(f"num_train_steps must be > 0, got {num_train_steps}")
        if prediction_type not in PREDICTION_TYPES:
            raise ValueError(f"prediction_type must be one of {', '.join(PREDICTION_TYPES)}, got {prediction_type!r}")
        self.num_train_steps = num_train_steps
        self.prediction_type = prediction_type
        self.clip_sample = clip_sample
        self.betas = beta_schedule(beta_schedule_name, num_train_steps)  # (T,) float64
        self.alphas_cumprod = torch.cumprod(1.0 - self.betas, dim=0)  # (T,) abar_t
        self.timesteps: torch.Tensor | None = None

    def set_timesteps(self, num_steps: int | None = None, device: torch.device | str | None = None) -> None:
        """Fill `.timesteps` (descending ints) with `num_steps` of the training steps (default: all of them)."""
        num_steps = num_steps or self.num_train_steps
        if not 0 < num_steps <= self.num_train_steps:
            raise ValueError(f"num_steps must be in [1, {self.num_train_steps}], got {num_steps}")
        total = self.num_train_steps
        spaced = np.round(total - np.arange(num_steps) * total / num_steps).astype(np.int64) - 1  # trailing spacing
        self.timesteps = torch.from_numpy(spaced).to(device)

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor | int) -> torch.Tensor:
        """A draw of q(x_t | x_0) = N(sqrt(abar_t) x_0, (1 - abar_t) I): x0, noise (B, ...), t (B,) or int."""
        abar = _per_item(self.alphas_cumprod[torch.as_tensor(t, device="cpu")], x0)
        return abar.sqrt() * x0 + (1.0 - abar).sqrt() * noise

    def _previous(self, t: torch.Tensor | int) -> tuple[int, int]:
        """(t, the timestep after t in `.timesteps`, or -1 at the end)."""
        if self.timesteps is None:
            raise RuntimeError("call set_timesteps(num_steps) before step()")
        if isinstance(t, torch.Tensor) and t.is_floating_point():
            raise ValueError(f"pass one of sampler.timesteps (integers), got {t}")
        t = int(t)
        where = (self.timesteps == t).nonzero()
        if not len(where):
            raise ValueError(f"timestep {t} is not one of sampler.timesteps {self.timesteps.tolist()}")
        index = int(where[0, 0])
        return t, int(self.timesteps[index + 1]) if index + 1 < len(self.timesteps) else -1

    def _abar(self, t: int) -> float:
        return 1.0 if t < 0 else float(self.alphas_cumprod[t])

    def posterior_variance(self, t: torch.Tensor | int) -> float:
        """Variance of q(x_{t'} | x_t, x_0) for the step from t to the next timestep t' (about 0 at the last step).

        Diffuser's value guidance scales its gradient by this (`scale_grad_by_std`); clipped at 1e-20 like
        Diffuser's log-variance.
        """
        t, prev = self._previous(t)
        abar, abar_prev = self._abar(t), self._abar(prev)
        return max((1.0 - abar / abar_prev) * (1.0 - abar_prev) / (1.0 - abar), 1e-20)

    def _predict_x0_and_epsilon(
        self, model_output: torch.Tensor, t: int, x: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        abar = self._abar(t)
        if self.prediction_type == "sample":
            pred_x0 = model_output
        else:
            pred_x0 = (x - math.sqrt(1.0 - abar) * model_output) / math.sqrt(abar)
        if self.clip_sample:
            pred_x0 = pred_x0.clamp(-1.0, 1.0)
        epsilon = (x - math.sqrt(abar) * pred_x0) / math.sqrt(1.0 - abar)
        return pred_x0, epsilon


class DDPMSampler(_GaussianSampler):
    """Ancestral DDPM sampling: x_{t'} ~ q(x_{t'} | x_t, x0_hat), the posterior with variance "fixed small".

    `prediction_type` "sample" (the network predicts x0; Diffuser Maze2D) or "epsilon"; `clip_sample` clamps
    x0_hat to [-1, 1] (Diffuser's clip_denoised). With all T steps, t' = t - 1 and this is Diffuser's p_sample.
    """

    def __init__(
        self,
        num_train_steps: int,
        beta_schedule: str = "cosine",
        prediction_type: str = "sample",
        clip_sample: bool = True,
    ):
        super().__init__(num_train_steps, beta_schedule, prediction_type, clip_sample)

    def step(
        self,
        model_output: torch.Tensor,
        t: torch.Tensor | int,
        x: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> StepOutput:
        t, prev = self._previous(t)
        abar, abar_prev = self._abar(t), self._abar(prev)
        beta = 1.0 - abar / abar_prev  # the effective beta between t and prev (beta_t when prev = t - 1)
        pred_x0, _ = self._predict_x0_and_epsilon(model_output, t, x)
        coef_x0 = math.sqrt(abar_prev) * beta / (1.0 - abar)
        coef_xt = math.sqrt(1.0 - beta) * (1.0 - abar_prev) / (1.0 - abar)
        mean = coef_x0 * pred_x0 + coef_xt * x
        if prev < 0:
            return StepOutput(mean, pred_x0)
        # Diffuser clips the log-variance at 1e-20; the variance is > 0 whenever prev >= 0.
        std = math.sqrt(max(beta * (1.0 - abar_prev) / (1.0 - abar), 1e-20))
        noise = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
        return StepOutput(mean + std * noise, pred_x0)


class DDIMSampler(_GaussianSampler):
    """DDIM (Song et al. 2021, eq. 12): deterministic with eta = 0, DDPM-like noise with eta = 1.

    x_{t'} = sqrt(abar_t') x0_hat + sqrt(1 - abar_t' - sigma^2) eps_hat + sigma z, with
    sigma = eta sqrt((1 - abar_t') / (1 - abar_t)) sqrt(1 - abar_t / abar_t'); abar after the last step is 1.
    """

    def __init__(
        self,
        num_train_steps: int,
        beta_schedule: str = "cosine",
        prediction_type: str = "sample",
        clip_sample: bool = True,
        eta: float = 0.0,
    ):
        if eta < 0:
            raise ValueError(f"eta must be >= 0, got {eta}")
        super().__init__(num_train_steps, beta_schedule, prediction_type, clip_sample)
        self.eta = eta

    def step(
        self,
        model_output: torch.Tensor,
        t: torch.Tensor | int,
        x: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> StepOutput:
        t, prev = self._previous(t)
        abar, abar_prev = self._abar(t), self._abar(prev)
        pred_x0, epsilon = self._predict_x0_and_epsilon(model_output, t, x)
        sigma = self.eta * math.sqrt((1.0 - abar_prev) / (1.0 - abar) * (1.0 - abar / abar_prev))
        prev_sample = math.sqrt(abar_prev) * pred_x0 + math.sqrt(max(1.0 - abar_prev - sigma**2, 0.0)) * epsilon
        if sigma > 0:
            noise = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
            prev_sample = prev_sample + sigma * noise
        return StepOutput(prev_sample, pred_x0)


class FlowEulerSampler:
    """Euler integration of a learned velocity field from noise (tau = 0) to data (tau = 1).

    Training path (conditional flow matching, Lipman et al. 2023, with minimum std `sigma_min`):
    x_tau = (1 - (1 - sigma_min) tau) noise + tau data, target velocity u = data - (1 - sigma_min) noise.
    Sampling: x_{i+1} = x_i + (tau_{i+1} - tau_i) v(x_i, tau_i). `schedule` is the list of tau values
    (default: the paper's 10 values, i.e. 9 Euler steps); without one, `set_timesteps(n)` spaces n steps evenly.
    """

    def __init__(self, schedule: Sequence[float] | None = PAPER_TAU_SCHEDULE, sigma_min: float = 0.0):
        if schedule is not None and not is_tau_schedule(schedule):
            raise ValueError(f"a tau schedule must rise strictly from 0.0 to 1.0 (two values or more), got {schedule}")
        if not 0 <= sigma_min < 1:
            raise ValueError(f"sigma_min must be in [0, 1), got {sigma_min}")
        self.schedule = None if schedule is None else tuple(float(v) for v in schedule)
        self.sigma_min = sigma_min
        self.taus: torch.Tensor | None = None  # (n + 1,) every tau, ending at 1
        self.timesteps: torch.Tensor | None = None  # (n,) the tau at which each step evaluates the velocity

    def set_timesteps(self, num_steps: int | None = None, device: torch.device | str | None = None) -> None:
        """Fill `.timesteps` from the schedule (num_steps must then be None or len(schedule) - 1)."""
        if self.schedule is not None:
            if num_steps not in (None, len(self.schedule) - 1):
                raise ValueError(
                    f"the tau schedule has {len(self.schedule) - 1} steps, not {num_steps}; "
                    "build FlowEulerSampler(schedule=None) for evenly spaced steps"
                )
            taus = torch.tensor(self.schedule, dtype=torch.float64)
        else:
            if not num_steps or num_steps <= 0:
                raise ValueError(f"num_steps must be > 0 without a tau schedule, got {num_steps}")
            taus = torch.linspace(0.0, 1.0, num_steps + 1, dtype=torch.float64)
        self.taus = taus.to(device)
        self.timesteps = self.taus[:-1]

    def add_noise(self, data: torch.Tensor, noise: torch.Tensor, tau: torch.Tensor | float) -> torch.Tensor:
        """The point x_tau of the conditional path from `noise` to `data`: (B, ...), tau (B,) or float."""
        tau = _per_item(tau if isinstance(tau, torch.Tensor) else torch.tensor(tau, dtype=torch.float64), data)
        return (1.0 - (1.0 - self.sigma_min) * tau) * noise + tau * data

    def target_velocity(self, data: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """d x_tau / d tau along the conditional path (constant in tau)."""
        return data - (1.0 - self.sigma_min) * noise

    def step(
        self,
        velocity: torch.Tensor,
        i: int,
        x: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> StepOutput:
        """Euler step i (0 <= i < len(timesteps)) from tau_i to tau_{i+1}; deterministic, `generator` unused."""
        if self.taus is None or self.timesteps is None:
            raise RuntimeError("call set_timesteps() before step()")
        if isinstance(i, torch.Tensor) and i.is_floating_point() or isinstance(i, float):
            raise ValueError(f"pass the step index i (an int in range(len(sampler.timesteps))), not tau {i}")
        i = int(i)
        if not 0 <= i < len(self.timesteps):
            raise ValueError(f"step index must be in [0, {len(self.timesteps)}), got {i}")
        tau, tau_next = float(self.taus[i]), float(self.taus[i + 1])
        # x_tau = (1 - (1 - s) tau) noise + tau data and v = data - (1 - s) noise
        # give data = (1 - (1 - s) tau) v + (1 - s) x_tau.
        pred_x0 = (1.0 - (1.0 - self.sigma_min) * tau) * velocity + (1.0 - self.sigma_min) * x
        return StepOutput(x + (tau_next - tau) * velocity, pred_x0)


def build_diffusion_sampler(config: DiffusionConfig) -> DDPMSampler | DDIMSampler:
    """The planning sampler a diffusion config names, with its timesteps set (`config.sample_steps`, 0: all)."""
    prediction = "epsilon" if config.predict_epsilon else "sample"
    if config.sampler == "ddim":
        sampler: DDPMSampler | DDIMSampler = DDIMSampler(
            config.num_train_steps, config.schedule, prediction, config.clip_denoised, config.eta
        )
    else:
        sampler = DDPMSampler(config.num_train_steps, config.schedule, prediction, config.clip_denoised)
    sampler.set_timesteps(config.sample_steps or None)
    return sampler


def build_flow_sampler(config: FlowConfig) -> FlowEulerSampler:
    """The Euler sampler over a flow config's tau schedule, with its timesteps set."""
    sampler = FlowEulerSampler(config.schedule, config.sigma_min)
    sampler.set_timesteps()
    return sampler


Sampler = DDPMSampler | DDIMSampler | FlowEulerSampler


def sampling_timesteps(sampler: Sampler) -> torch.Tensor:
    """The sampler's timesteps in sampling order; it must have had set_timesteps() called."""
    assert sampler.timesteps is not None, "call sampler.set_timesteps() first"
    return sampler.timesteps


def sampler_step(
    sampler: Sampler,
    output: torch.Tensor,
    index: int,
    t: torch.Tensor,
    x: torch.Tensor,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """One step of any sampler here, from the network's output at step `index` (timestep t) of `timesteps`.

    The Gaussian samplers take the timestep and a generator; the flow Euler sampler takes the step index.
    """
    if isinstance(sampler, FlowEulerSampler):
        return sampler.step(output, index, x).prev_sample
    return sampler.step(output, t, x, generator).prev_sample
