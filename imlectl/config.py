"""Typed, frozen configs, TOML presets and `--set section.key=value` overrides.

A preset is a TOML file under `imlectl/presets/<domain>/<task>.toml` with one table per config class
below; every key is listed. `resolve_preset` loads it, applies overrides (an unknown key is an error
listing the valid ones) and returns a `RunConfig`, whose `as_dict()` goes into every manifest.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from importlib import resources
from itertools import pairwise
from typing import Any, Final, get_type_hints

from imlectl.errors import ConfigError

LAYOUTS: Final = ("channels-first", "channels-last", "time-major")  # memory layouts (imlectl/models/unet.py)
LR_SCHEDULES: Final = ("constant", "linear")  # the learning rate after warm-up (imlectl/training/loop.py)


def check_layout(layout: str) -> None:
    """ConfigError for a memory layout that is not one of LAYOUTS."""
    if layout not in LAYOUTS:
        raise ConfigError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")


@dataclass(frozen=True)
class TaskConfig:
    name: str  # task id, e.g. "maze2d-umaze"
    horizon: int  # planning horizon H in environment steps

    def __post_init__(self) -> None:
        _positive(self, "horizon")


@dataclass(frozen=True)
class UNetConfig:
    base_dim: int = 32  # channels of the first U-Net level
    dim_mults: tuple[int, ...] = (1, 2, 4, 8)  # channel multiplier per level; H must divide by 2^(levels-1)
    latent_dim: int = 3  # latent channels per time step, the U-Net's input
    kernel_size: int = 5  # temporal convolution kernel
    cond_dim: int = 128  # width of the condition embedding that feeds every FiLM layer
    groups: int = 8  # GroupNorm groups
    attention: bool = False  # Diffuser's linear attention after each level's blocks (its halfcheetah setting)

    def __post_init__(self) -> None:
        for name in ("base_dim", "latent_dim", "kernel_size", "cond_dim", "groups"):
            _positive(self, name)
        if not self.dim_mults or any(m <= 0 for m in self.dim_mults):
            raise ConfigError(f"model.dim_mults must be positive integers, got {list(self.dim_mults)}")
        if self.kernel_size % 2 == 0:
            raise ConfigError(f"model.kernel_size must be odd, got {self.kernel_size}")
        if any((self.base_dim * m) % self.groups for m in self.dim_mults):
            raise ConfigError(f"model.base_dim * each multiplier must divide by model.groups ({self.groups})")


@dataclass(frozen=True)
class IMLEConfig:
    num_candidates: int = 10  # K latent codes drawn per training item when selecting the nearest
    select_size: int = 64  # |S|: items whose latents are selected together (paper Algorithm 1)
    inner_steps: int = 10  # L: mini-batches drawn from S before the next selection (paper's code: 1, every batch)
    latent_noise: float = 0.1  # std of Gaussian jitter added to a selected latent (paper's code: noise_coef)
    action_weight: float = 1.0  # loss weight of the first step's action (Diffuser's action_weight; locomotion 10)
    adaptive: bool = False  # Adaptive IMLE: a latent and threshold kept per window (paper's code: ada_imle)
    adaptive_threshold: float = 0.98  # a window's new threshold, as a fraction of its distance (eps_threshold)

    def __post_init__(self) -> None:
        for name in ("num_candidates", "select_size", "inner_steps"):
            _positive(self, name)
        if self.latent_noise < 0:
            raise ConfigError(f"imle.latent_noise must be >= 0, got {self.latent_noise}")
        if not self.action_weight > 0:
            raise ConfigError(f"imle.action_weight must be > 0, got {self.action_weight}")
        if not 0 < self.adaptive_threshold <= 1:
            raise ConfigError(f"imle.adaptive_threshold must be in (0, 1], got {self.adaptive_threshold}")
        if self.adaptive and self.inner_steps != 1:
            raise ConfigError("imle.adaptive selects for every mini-batch: set imle.inner_steps=1")


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 100_000  # gradient steps
    batch_size: int = 32  # mini-batch size
    accumulate: int = 1  # mini-batches whose gradients are summed into one optimizer step (paper's code: 2)
    lr: float = 1e-4  # Adam learning rate after warm-up
    warmup_steps: int = 500  # linear learning-rate warm-up
    lr_schedule: str = "constant"  # after warm-up: "constant", or "linear" decay to 0 at train.steps
    grad_clip: float = 1.0  # max global gradient norm; 0 disables (paper's code: none)
    ema_decay: float = 0.995  # EMA of the weights, used for planning
    ema_every: int = 1  # optimizer steps between EMA updates (paper's code: 10)
    ema_start: int = 0  # until this step the EMA is a copy of the weights (paper's code: 2000)
    precision: str = "fp32"  # "fp32", "bf16" (CPU autocast; AMX makes it faster) or "auto" (imlectl/cpu_features.py)
    layout: str = "channels-first"  # the U-Net's memory layout, one of LAYOUTS (imlectl/models/unet.py)
    compile: bool = False  # torch.compile the U-Net: about 2 minutes of compilation, then faster steps
    log_every: int = 50  # steps between training-log rows
    checkpoint_every: int = 500  # steps between checkpoints; a multiple of imle.inner_steps

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "accumulate", "ema_every", "log_every", "checkpoint_every"):
            _positive(self, name)
        _one_of(self, "lr_schedule", LR_SCHEDULES)
        if self.ema_start < 0:
            raise ConfigError(f"train.ema_start must be >= 0, got {self.ema_start}")
        if not self.lr > 0 or self.lr == float("inf"):
            raise ConfigError(f"train.lr must be > 0, got {self.lr}")
        if not 0 <= self.ema_decay < 1:
            raise ConfigError(f"train.ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.precision not in ("fp32", "bf16", "auto"):
            raise ConfigError(f"train.precision must be 'fp32', 'bf16' or 'auto', got {self.precision!r}")
        if self.layout not in LAYOUTS:
            raise ConfigError(f"train.layout must be one of {', '.join(LAYOUTS)}; got {self.layout!r}")
        if self.warmup_steps < 0 or self.grad_clip < 0:
            raise ConfigError("train.warmup_steps and train.grad_clip must be >= 0")


@dataclass(frozen=True)
class PlanConfig:
    num_candidates: int = 1  # trajectories generated per plan in one forward pass (paper Maze2D: 1)

    def __post_init__(self) -> None:
        _positive(self, "num_candidates")


# The paper's CFM Euler schedule (appendix planning table): 10 tau values, 9 Euler steps, dense near the data.
PAPER_TAU_SCHEDULE: tuple[float, ...] = (0.0, 0.5, 0.8, 0.85, 0.9, 0.92, 0.94, 0.96, 0.98, 1.0)


def is_tau_schedule(values: Sequence[float]) -> bool:
    """Whether `values` rise strictly from 0.0 to 1.0, two values or more (a flow-matching Euler schedule)."""
    values = list(values)
    return len(values) >= 2 and values[0] == 0.0 and values[-1] == 1.0 and all(b > a for a, b in pairwise(values))


@dataclass(frozen=True)
class DiffusionConfig:
    """The diffusion family (Diffuser, janner2022diffuser); defaults are Diffuser's maze2d-umaze config."""

    num_train_steps: int = 64  # diffusion steps T (Diffuser maze2d: umaze 64, medium and large 256)
    schedule: str = "cosine"  # beta schedule: "cosine" (Diffuser) or "linear" (DDPM)
    predict_epsilon: bool = False  # the network predicts the noise (True) or the clean trajectory (Diffuser Maze2D)
    clip_denoised: bool = True  # clamp the predicted clean trajectory to the normalised range [-1, 1]
    loss: str = "l2"  # "l1" or "l2" on the prediction
    sampler: str = "ddpm"  # "ddpm" (ancestral, Diffuser) or "ddim"
    sample_steps: int = 0  # denoising steps at planning time; 0 means all num_train_steps
    eta: float = 0.0  # DDIM noise scale (0: deterministic)
    inpaint: bool = True  # hold the first and last observation at the start and goal (Diffuser Maze2D)
    film_condition: bool = False  # also feed (start, goal) to the FiLM encoder (Diffuser: inpainting only)
    action_weight: float = 1.0  # loss weight of the first step's action (Diffuser: locomotion 10, Maze2D 1)

    def __post_init__(self) -> None:
        _positive(self, "num_train_steps")
        if not self.action_weight > 0:
            raise ConfigError(f"diffusion.action_weight must be > 0, got {self.action_weight}")
        _one_of(self, "schedule", ("cosine", "linear"))
        _one_of(self, "loss", ("l1", "l2"))
        _one_of(self, "sampler", ("ddpm", "ddim"))
        if not 0 <= self.sample_steps <= self.num_train_steps:
            raise ConfigError(
                f"diffusion.sample_steps must be in [0, diffusion.num_train_steps = {self.num_train_steps}], "
                f"got {self.sample_steps}"
            )
        if self.eta < 0:
            raise ConfigError(f"diffusion.eta must be >= 0, got {self.eta}")


@dataclass(frozen=True)
class FlowConfig:
    """The conditional flow matching family (Lipman et al. 2023; the paper's CFM baseline)."""

    schedule: tuple[float, ...] = PAPER_TAU_SCHEDULE  # Euler tau values from 0 (noise) to 1 (data), paper appendix
    sigma_min: float = 0.0  # std of the conditional path at the data end (0: straight paths)
    loss: str = "l2"  # "l1" (paper's navigation CFM) or "l2" on the velocity
    inpaint: bool = True  # hold the first and last observation at the start and goal, as the diffusion family
    film_condition: bool = False  # also feed (start, goal) to the FiLM encoder

    @property
    def sample_steps(self) -> int:
        """Euler steps: one fewer than the schedule's values."""
        return len(self.schedule) - 1

    def __post_init__(self) -> None:
        if not is_tau_schedule(self.schedule):
            raise ConfigError(
                f"flow.schedule must rise strictly from 0.0 to 1.0 (two values or more), got {list(self.schedule)}"
            )
        if not 0 <= self.sigma_min < 1:
            raise ConfigError(f"flow.sigma_min must be in [0, 1), got {self.sigma_min}")
        _one_of(self, "loss", ("l1", "l2"))


@dataclass(frozen=True)
class ValueConfig:
    """A learned trajectory value (Diffuser's ValueFunction) and how locomotion planners use it.

    Defaults are Diffuser's locomotion config (docs/sources.md, "Diffuser"): the value network has its own U-Net
    encoder (dim 32, mults (1, 2, 4, 8)); the Diffuser planner ascends its gradient `guide_steps` times before
    every denoising step, scaled by `guide_scale` and the posterior variance, and not below `t_stopgrad`;
    the IMLE planner ranks its candidates by it (paper: score-ranked MPC).
    """

    base_dim: int = 32  # channels of the value network's first level
    dim_mults: tuple[int, ...] = (1, 2, 4, 8)  # its channel multipliers; every level halves the length
    discount: float = 0.99  # training target: the window's discounted return
    guide_steps: int = 2  # Diffuser n_guide_steps
    guide_scale: float = 0.1  # Diffuser scale
    t_stopgrad: int = 2  # no guidance at diffusion steps t < t_stopgrad (Diffuser)
    scale_grad_by_std: bool = True  # multiply the gradient by the posterior variance (Diffuser)

    def __post_init__(self) -> None:
        _positive(self, "base_dim")
        if not self.dim_mults or any(m <= 0 for m in self.dim_mults):
            raise ConfigError(f"value.dim_mults must be positive integers, got {list(self.dim_mults)}")
        if not 0 < self.discount <= 1:
            raise ConfigError(f"value.discount must be in (0, 1], got {self.discount}")
        if self.guide_steps < 0 or self.guide_scale < 0 or self.t_stopgrad < 0:
            raise ConfigError("value.guide_steps, value.guide_scale and value.t_stopgrad must be >= 0")


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run needs; the architecture part is fixed once training starts.

    The rules here hold for every model family; a family's own rules (the cIMLE selection's) are its spec's
    (`Family.validate`, imlectl/families.py).
    """

    task: TaskConfig
    model: UNetConfig
    imle: IMLEConfig
    train: TrainConfig
    plan: PlanConfig
    # Optional family sections: presets and checkpoints without them get the defaults.
    diffusion: DiffusionConfig = dataclasses.field(default_factory=DiffusionConfig)
    flow: FlowConfig = dataclasses.field(default_factory=FlowConfig)
    value: ValueConfig = dataclasses.field(default_factory=ValueConfig)

    def __post_init__(self) -> None:
        levels = len(self.model.dim_mults) - 1
        if self.task.horizon % (2**levels):
            raise ConfigError(
                f"task.horizon {self.task.horizon} must divide by 2^{levels} for model.dim_mults "
                f"{list(self.model.dim_mults)}"
            )

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every resolved value."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> RunConfig:
        """Rebuild from `as_dict()` output (a checkpoint's config.json)."""
        return _build(record, source="config")


_SECTIONS: dict[str, type] = {
    "task": TaskConfig,
    "model": UNetConfig,
    "imle": IMLEConfig,
    "train": TrainConfig,
    "plan": PlanConfig,
    "diffusion": DiffusionConfig,
    "flow": FlowConfig,
    "value": ValueConfig,
}


def preset_names() -> list[str]:
    """All preset names, e.g. ["maze2d-large", "maze2d-medium", "maze2d-umaze"]."""
    root = resources.files("imlectl.presets")
    names = []
    for domain in root.iterdir():
        if domain.is_dir():
            names += [
                f"{domain.name}-{p.name.removesuffix('.toml')}" for p in domain.iterdir() if p.name.endswith(".toml")
            ]
    return sorted(names)


def load_preset(name: str) -> dict[str, Any]:
    """The raw TOML tables of a preset."""
    domain, _, task = name.partition("-")
    path = resources.files("imlectl.presets") / domain / f"{task}.toml"
    if not task or not path.is_file():
        raise ConfigError(f"unknown preset {name!r}; known presets: {', '.join(preset_names())}")
    return tomllib.loads(path.read_text())


def resolve_preset(name: str, overrides: list[str] | None = None) -> RunConfig:
    """Load a preset, apply `section.key=value` overrides, validate, and return the RunConfig.

    `train.precision=auto` becomes bf16 or fp32 here, by what this CPU runs fast, so the run records which.
    """
    record = load_preset(name)
    for item in overrides or []:
        apply_override(record, item)
    config = _build(record, source=f"preset {name}")
    if config.train.precision != "auto":
        return config
    from imlectl.cpu_features import auto_precision

    return replace(config, train=replace(config.train, precision=auto_precision()))


def apply_override(record: dict[str, Any], item: str) -> None:
    """Apply one `section.key=value` override in place; the value is parsed as TOML."""
    key, sep, raw = item.partition("=")
    section, _, field_name = key.strip().partition(".")
    if not sep or section not in _SECTIONS or not field_name:
        raise ConfigError(f"`overrides` {item!r}: expected section.key=value with section in {', '.join(_SECTIONS)}")
    valid = [f.name for f in fields(_SECTIONS[section])]
    if field_name not in valid:
        raise ConfigError(
            f"`overrides` {item!r}: unknown key {key!r}; valid keys: {', '.join(f'{section}.{v}' for v in valid)}"
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word such as bf16
    record.setdefault(section, {})[field_name] = value


def numeric_overrides(
    section: str, items: Sequence[str], valid: Sequence[str], integers: Sequence[str] = ()
) -> dict[str, float | int]:
    """`name=value` items of a repeatable option (config key `section`: cost, mppi) as numbers; ConfigError naming
    `valid`."""
    values: dict[str, float | int] = {}
    for item in items:
        key, sep, raw = (part.strip() for part in item.partition("="))
        if not sep or key not in valid:
            raise ConfigError(f"`{section}` {item!r}: expected name=value with name in {', '.join(valid)}")
        integer = key in integers
        try:
            values[key] = int(raw) if integer else float(raw)
        except ValueError:
            raise ConfigError(
                f"`{section}` {item!r}: {raw!r} is not {'an integer' if integer else 'a number'}"
            ) from None
    return values


def _build(record: dict[str, Any], source: str) -> RunConfig:
    parts = {}
    for section, cls in _SECTIONS.items():
        table = dict(record.get(section, {}))
        hints = get_type_hints(cls)
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - valid)
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {', '.join(f'{section}.{k}' for k in unknown)}")
        for key, value in table.items():
            table[key] = _coerce(value, hints[key], f"{section}.{key}", source)
        try:
            parts[section] = cls(**table)
        except TypeError as exc:
            raise ConfigError(f"{source}: section [{section}]: {exc}") from None
    return RunConfig(**parts)


def _coerce(value: Any, hint: Any, key: str, source: str) -> Any:
    if hint == tuple[int, ...]:
        if not isinstance(value, list | tuple) or not all(isinstance(v, int) for v in value):
            raise ConfigError(f"{source}: {key} must be a list of integers, got {value!r}")
        return tuple(value)
    if hint == tuple[float, ...]:
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            raise ConfigError(f"{source}: {key} must be a list of numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if hint is bool and not isinstance(value, bool):
        raise ConfigError(f"{source}: {key} must be true or false, got {value!r}")
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint is float and isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{source}: {key} must be a finite number, got {value!r}")
    if hint in (int, float, str) and not isinstance(value, hint) or isinstance(value, bool) and hint is not bool:
        raise ConfigError(f"{source}: {key} must be {hint.__name__}, got {value!r}")
    return value


def _one_of(obj: object, name: str, choices: tuple[str, ...]) -> None:
    value = getattr(obj, name)
    section = {v: k for k, v in _SECTIONS.items()}.get(type(obj), type(obj).__name__)
    if value not in choices:
        raise ConfigError(f"{section}.{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")


def _positive(obj: object, name: str) -> None:
    value = getattr(obj, name)
    section = {v: k for k, v in _SECTIONS.items()}.get(type(obj), type(obj).__name__)
    if value <= 0:
        raise ConfigError(f"{section}.{name} must be > 0, got {value}")
