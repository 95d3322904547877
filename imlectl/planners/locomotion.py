"""Locomotion planners: score-ranked IMLE MPC and value-guided Diffuser, K candidates from the current state.

Paper IV-D (locomotion): generate 64 trajectories conditioned on the current observation, score each with a
learned value, execute the first action of the best and replan every step. Diffuser
(janner2022diffuser, `diffuser/sampling/functions.py::n_step_guided_p_sample`, `guides.py`): from noise,
the current observation inpainted into the first step, and before every denoising step `guide_steps`
ascents `x <- x + scale * var_t * grad_x V(x, t)` (no guidance below `t_stopgrad`, `var_t` the posterior
variance when `scale_grad_by_std`), the observation written in again after each; the samples are
ranked by the value the last guidance step computed (Diffuser's `y`). `Plan.costs` is minus the value;
timings: generate = the generator or the denoiser and sampler, refine = the value gradients (Diffuser only),
select = scoring and ranking.

The networks are the IMLE generator (imlectl/models/imle.py) or the denoiser (imlectl/models/diffusion.py),
and the value function (imlectl/models/value.py), trained (`load_locomotion_planner`, for `imlectl eval --task
hopper`) or with random weights (`imlectl bench --task loco`). With `runtime.dtype` int8 the imle planner runs
both its networks on their int8 graphs (imlectl/planners/int8.py, `Int8Networks`): the generator calibrated on
the given latents and conditions (a run's training windows, or bench's hopper states), the value on the float32
generator's outputs for them at step 0, the step it scores at.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Final, NamedTuple

import numpy as np
import torch
from torch import nn

from imlectl.config import ValueConfig
from imlectl.devices import synchronize
from imlectl.errors import ConfigError
from imlectl.families import FAMILIES
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.diffusion import Inpainting, TemporalDenoiser, start_inpainting
from imlectl.models.frozen import network_forward
from imlectl.models.imle import IMLEGenerator
from imlectl.models.precision import INT8
from imlectl.models.runtime import DEFAULT_RUNTIME, Runtime
from imlectl.models.samplers import DDPMSampler, build_diffusion_sampler
from imlectl.models.value import ValueFunction
from imlectl.planners.base import PlanContext
from imlectl.planners.generator import GeneratorPlanner, Sampled
from imlectl.planners.int8 import (
    DEFAULT_CALIBRATION_WINDOWS,
    Calibration,
    Int8Network,
    int8_network,
    windows_calibration,
)

INT8_PLANNERS: Final = ("imle",)  # the locomotion planners whose networks run int8 (`runtime.dtype` int8)
VALUE_INPUTS: Final = ("x", "t")  # the value function's forward arguments: trajectories (N, H, D), steps (N,)


def _value_costs(values: torch.Tensor, num_candidates: int) -> np.ndarray:
    """Costs = -values (B, K), numpy, from the values (B K,) of K candidates per problem."""
    return -values.float().cpu().view(-1, num_candidates).numpy()


class _ValueRanked(GeneratorPlanner[PlanContext]):
    """A locomotion planner: conditioned on the current observation, its candidates ranked by a value function."""

    def __init__(
        self, model: nn.Module, value: ValueFunction, info: CheckpointInfo, num_candidates: int, graph: str | None
    ):
        super().__init__(model, info, num_candidates, graph)
        self.value = value.eval()
        self._obs_norm = info.normalizer.sliced(0, info.observation_dim)

    def condition(self, ctx: PlanContext) -> torch.Tensor:
        """The current observation, normalised: (B, O)."""
        return torch.from_numpy(self._obs_norm.normalize(ctx.observation))


class Int8Networks(NamedTuple):
    """The imle planner's networks on their int8 graphs."""

    generator: Int8Network  # (z (N, latent_dim, H), cond (B_c, C)) -> normalised trajectories (N, H, D)
    value: Int8Network  # (x (N, H, D), t ()) -> values (N,)

    def record(self) -> dict[str, Any]:
        """What an evaluation or benchmark records: each network's quantization record."""
        return {"generator": self.generator.record, "value": self.value.record}


def int8_networks(model: IMLEGenerator, value: ValueFunction, calibration: Calibration) -> Int8Networks:
    """`model` and `value` on their int8 graphs: the generator calibrated on `calibration`, the value function on
    the float32 generator's outputs for it at step 0 (the step it scores candidates at); ConfigError without the
    deploy extra."""
    inputs = {name: torch.from_numpy(x) for name, x in calibration.inputs.items()}
    generator = int8_network(model, inputs, calibration.record)
    with torch.no_grad():  # not inference_mode: the export traces these tensors
        trajectories = model(*inputs.values())
    scored = dict(zip(VALUE_INPUTS, (trajectories, torch.zeros(len(trajectories))), strict=True))
    outputs = "the float32 generator's outputs for the generator's calibration inputs, at step 0"
    return Int8Networks(generator, int8_network(value, scored, calibration.record | {"inputs": outputs}))


class LocomotionIMLEPlanner(_ValueRanked):
    """Score-ranked IMLE: K candidates from one generator pass, the one of highest value chosen.

    The core's hooks (imlectl/planners/generator.py) on normalised candidates (B, K, H, D): the value scores them
    where they are (on the network's device), `trajectories` unnormalises them. With `int8` both networks run on
    their int8 graphs instead, and `quantization` holds their records (None: the torch networks).
    """

    name = "imle"

    def __init__(
        self,
        model: IMLEGenerator,
        value: ValueFunction,
        info: CheckpointInfo,
        num_candidates: int,
        graph: str = "eager",
        int8: Int8Networks | None = None,
    ):
        super().__init__(model, value, info, num_candidates, graph)
        self._value = network_forward(value, graph)
        self.quantization = None if int8 is None else int8.record()
        if int8 is not None:
            self._forward, self._value = int8.generator, int8.value

    def sample(self, ctx: PlanContext, generator: torch.Generator | None) -> Sampled:
        """Normalised candidates (B, K, H, D) on the network's device, their computation finished."""
        normalised = self.generate(ctx, generator)
        synchronize(normalised.device)
        return Sampled(normalised)

    def score(self, candidates: torch.Tensor, ctx: PlanContext) -> np.ndarray:
        """Minus the value at t = 0 of every candidate: (B, K)."""
        flat = candidates.flatten(0, 1)
        values = self._value(flat, torch.zeros((), dtype=flat.dtype, device=flat.device))  # t = 0 for all
        return _value_costs(values, self.num_candidates)

    def trajectories(self, candidates: torch.Tensor, ctx: PlanContext) -> np.ndarray:
        return self.info.normalizer.unnormalize(candidates.float().cpu()).numpy()


class _Denoised(NamedTuple):
    """The Diffuser's samples and the value the last guidance step computed (None: no guidance step ran)."""

    x: torch.Tensor  # (B K, H, D) normalised
    values: torch.Tensor | None  # (B K,)


class LocomotionDiffuserPlanner(_ValueRanked):
    """Diffuser with value guidance: K samples denoised together from the current observation, ranked by value.

    The core's hooks: `sample` is the guided denoising loop (guidance timed as refine), `score` minus the value.
    """

    name = "diffuser"
    grad_mode = torch.no_grad  # the guidance takes gradients of the value

    def __init__(
        self,
        model: TemporalDenoiser,
        value: ValueFunction,
        info: CheckpointInfo,
        num_candidates: int,
        guidance: ValueConfig | None = None,
        sampler: DDPMSampler | None = None,
    ):
        super().__init__(model, value, info, num_candidates, graph=None)
        self.guidance = guidance or info.run.value
        built = sampler or build_diffusion_sampler(info.run.diffusion)
        if not isinstance(built, DDPMSampler):
            raise ValueError("value-guided Diffuser samples with DDPM (diffusion.sampler = 'ddpm')")
        self.sampler = built
        self._value_dtype = next(value.parameters()).dtype

    def guide(self, x: torch.Tensor, t: torch.Tensor, known: Inpainting) -> tuple[torch.Tensor, torch.Tensor | None]:
        """`guide_steps` value ascents from x (N, H, D) at step t; returns (x, V(x, t) before the last ascent).

        Below `t_stopgrad` the value and its gradient are still computed (Diffuser zeroes the gradient there).
        """
        g = self.guidance
        scale = g.guide_scale * (self.sampler.posterior_variance(t) if g.scale_grad_by_std else 1.0)
        value = None
        for _ in range(g.guide_steps):
            with torch.enable_grad():
                point = x.detach().requires_grad_(True)
                value = self.value(point.to(self._value_dtype), t).float()
                (grad,) = torch.autograd.grad(value.sum(), point)
            if int(t) >= g.t_stopgrad:
                x = known.apply(x + scale * grad)
        return x, None if value is None else value.detach()

    def sample(self, ctx: PlanContext, generator: torch.Generator | None) -> Sampled:
        """K samples per problem denoised from noise with the observation inpainted, guided before every step."""
        dtype = next(self.model.parameters()).dtype  # the sampler and guide run in float32, the network in its own
        k, horizon, dim = self.num_candidates, self.info.run.task.horizon, self.info.transition_dim
        start = self.condition(ctx).repeat_interleave(k, dim=0)
        known = start_inpainting(start, horizon, dim)
        x = known.apply(torch.randn((len(start), horizon, dim), generator=generator))
        guide_s, values = 0.0, None
        for t in self.sampler.timesteps:
            guided = time.perf_counter()
            x, values = self.guide(x, t, known)
            guide_s += time.perf_counter() - guided
            output = self.model(x.to(dtype), t, start.to(dtype)).float()
            x = known.apply(self.sampler.step(output, t, x, generator).prev_sample)
        return Sampled(_Denoised(x, values), guide_s * 1e3)

    def score(self, candidates: _Denoised, ctx: PlanContext) -> np.ndarray:
        """Minus the value the last guidance step computed (or, without guidance, the value at t = 0): (B, K)."""
        x, values = candidates
        if values is None or not self.guidance.guide_steps:
            values = self.value(x.to(self._value_dtype), torch.zeros(len(x), dtype=torch.long))
        return _value_costs(values, self.num_candidates)

    def trajectories(self, candidates: _Denoised, ctx: PlanContext) -> np.ndarray:
        k, horizon, dim = self.num_candidates, self.info.run.task.horizon, self.info.transition_dim
        return self.info.normalizer.unnormalize(candidates.x).view(-1, k, horizon, dim).numpy()


# --planner names of `imlectl eval --task hopper|walker2d|halfcheetah`: each family's `locomotion_planner`
_GENERATOR_FAMILIES: dict[str, str] = {f.locomotion_planner: f.name for f in FAMILIES.values() if f.locomotion_planner}
LOCOMOTION_PLANNERS: tuple[str, ...] = tuple(_GENERATOR_FAMILIES)


def load_locomotion_planner(
    name: str,
    checkpoint: Path,
    value_checkpoint: Path,
    num_candidates: int | None = None,
    runtime: Runtime = DEFAULT_RUNTIME,
    calibration: Path | None = None,
    calibration_seed: int = 0,
) -> LocomotionIMLEPlanner | LocomotionDiffuserPlanner:
    """Planner `name` around a trained generator (imle) or denoiser (diffuser) and a trained value function.

    `runtime` (imlectl/models/runtime.py): device cuda runs the imle planner's networks on the GPU (Diffuser:
    CPU only); dtype int8 runs them on their int8 graphs, calibrated on DEFAULT_CALIBRATION_WINDOWS windows of
    `calibration` (the generator's training windows) drawn with `calibration_seed`.

    Both runs must come from the same windows (the value scores candidates in the generator's normalised
    units); the diffuser's value must share its diffusion schedule. ConfigError names the mismatch.
    """
    from imlectl.models.registry import load_model

    if name not in LOCOMOTION_PLANNERS:
        raise ConfigError(f"unknown locomotion `planner` {name!r}; known: {', '.join(LOCOMOTION_PLANNERS)}")
    check_locomotion_runtime(name, runtime, calibration is not None)
    model, info = load_model(checkpoint)
    value, value_info = load_model(value_checkpoint)
    family = _GENERATOR_FAMILIES[name]
    if info.family != family:
        raise ConfigError(f"{checkpoint}: a {info.family} run; `planner` {name} needs a {family} run")
    if value_info.family != "value":
        raise ConfigError(f"{value_checkpoint}: a {value_info.family} run; `value` needs `train --model value`")
    if value_info.data_sha256 != info.data_sha256:
        raise ConfigError(f"{value_checkpoint}: trained on other windows than {checkpoint}; train both on one")
    value_steps, steps = value_info.run.diffusion.num_train_steps, info.run.diffusion.num_train_steps
    if name == "diffuser" and value_steps != steps:
        raise ConfigError(
            f"{value_checkpoint}: trained over {value_steps} diffusion steps, the denoiser over {steps}; "
            "train the value with the denoiser's preset"
        )
    k = num_candidates or info.run.plan.num_candidates
    if calibration is None:
        return locomotion_planner(name, model, value, info, k, runtime)
    count = DEFAULT_CALIBRATION_WINDOWS
    inputs = windows_calibration(calibration, info, model.latent_dim, count, calibration_seed)
    return locomotion_planner(name, model, value, info, k, runtime, inputs)


def check_locomotion_runtime(name: str, runtime: Runtime, calibrated: bool) -> None:
    """ConfigError for a runtime locomotion planner `name` cannot run with (Diffuser: the CPU only, no int8
    networks), or for int8 without calibration inputs and calibration inputs without int8 (`calibrated`)."""
    if runtime.device != "cpu" and name != "imle":
        raise ConfigError(
            f"locomotion planner {name!r} runs on the CPU only; `runtime.device` {runtime.device} works for imle"
        )
    if runtime.dtype == INT8 and name not in INT8_PLANNERS:
        raise ConfigError(
            f"locomotion planner {name!r} has no int8 networks; `runtime.dtype` int8 is for {', '.join(INT8_PLANNERS)}"
        )
    if runtime.dtype == INT8 and not calibrated:
        raise ConfigError("`runtime.dtype` int8 needs `calibration`, the generator's training windows")
    if calibrated and runtime.dtype != INT8:
        raise ConfigError(f"`calibration` calibrates `runtime.dtype` int8; the networks run {runtime.dtype}")


def locomotion_planner(
    name: str,
    model: nn.Module,
    value: nn.Module,
    info: CheckpointInfo,
    num_candidates: int,
    runtime: Runtime,
    calibration: Calibration | None = None,
) -> LocomotionIMLEPlanner | LocomotionDiffuserPlanner:
    """Planner `name` (imle or diffuser) around built networks, cast and laid out as `runtime` says; dtype int8
    quantizes the imle planner's networks on `calibration` (`int8_networks`)."""
    from imlectl.models.precision import set_precision
    from imlectl.models.unet import set_layout

    check_locomotion_runtime(name, runtime, calibration is not None)
    model, value = (set_precision(net, runtime.dtype, runtime.torch_device) for net in (model, value))
    set_layout(model, runtime.layout)
    set_layout(value, runtime.layout)
    if name == "imle":
        int8 = None if calibration is None else int8_networks(model, value, calibration)
        return LocomotionIMLEPlanner(model, value, info, num_candidates, graph=runtime.graph, int8=int8)
    return LocomotionDiffuserPlanner(model, value, info, num_candidates)
