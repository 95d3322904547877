"""Typed, frozen configs, TOML presets and `--set section.key=value` overrides.

A preset is a TOML file under `imlectl/presets/<domain>/<task>.toml` with one table per config class
below; every key is listed. `resolve_preset` loads it, applies overrides (an unknown key is an error
listing the valid ones) and returns a `RunConfig`, whose `as_dict()` goes into every manifest.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from typing import Any, get_type_hints

from imlectl.errors import ConfigError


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
    inner_steps: int = 10  # L: gradient steps on mini-batches of S before the next selection
    latent_noise: float = 0.1  # std of Gaussian jitter added to a selected latent (paper's code: 0.1)

    def __post_init__(self) -> None:
        for name in ("num_candidates", "select_size", "inner_steps"):
            _positive(self, name)
        if self.latent_noise < 0:
            raise ConfigError(f"imle.latent_noise must be >= 0, got {self.latent_noise}")


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 100_000  # gradient steps
    batch_size: int = 32  # mini-batch size
    lr: float = 1e-4  # Adam learning rate after warm-up
    warmup_steps: int = 500  # linear learning-rate warm-up
    grad_clip: float = 1.0  # max global gradient norm; 0 disables
    ema_decay: float = 0.995  # EMA of the weights, used for planning
    precision: str = "fp32"  # "fp32" or "bf16" (CPU autocast; AMX makes it faster)
    log_every: int = 50  # steps between training-log rows
    checkpoint_every: int = 500  # steps between checkpoints; a multiple of imle.inner_steps

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "log_every", "checkpoint_every"):
            _positive(self, name)
        if self.lr <= 0:
            raise ConfigError(f"train.lr must be > 0, got {self.lr}")
        if not 0 <= self.ema_decay < 1:
            raise ConfigError(f"train.ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.precision not in ("fp32", "bf16"):
            raise ConfigError(f"train.precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if self.warmup_steps < 0 or self.grad_clip < 0:
            raise ConfigError("train.warmup_steps and train.grad_clip must be >= 0")


@dataclass(frozen=True)
class PlanConfig:
    num_candidates: int = 1  # trajectories generated per plan in one forward pass (paper Maze2D: 1)

    def __post_init__(self) -> None:
        _positive(self, "num_candidates")


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run needs; the architecture part is fixed once training starts."""

    task: TaskConfig
    model: UNetConfig
    imle: IMLEConfig
    train: TrainConfig
    plan: PlanConfig

    def __post_init__(self) -> None:
        levels = len(self.model.dim_mults) - 1
        if self.task.horizon % (2**levels):
            raise ConfigError(
                f"task.horizon {self.task.horizon} must divide by 2^{levels} for model.dim_mults "
                f"{list(self.model.dim_mults)}"
            )
        if self.train.checkpoint_every % self.imle.inner_steps:
            raise ConfigError("train.checkpoint_every must be a multiple of imle.inner_steps")
        if self.imle.select_size < self.train.batch_size:
            raise ConfigError("imle.select_size must be >= train.batch_size")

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
    """Load a preset, apply `section.key=value` overrides, validate, and return the RunConfig."""
    record = load_preset(name)
    for item in overrides or []:
        apply_override(record, item)
    return _build(record, source=f"preset {name}")


def apply_override(record: dict[str, Any], item: str) -> None:
    """Apply one `section.key=value` override in place; the value is parsed as TOML."""
    key, sep, raw = item.partition("=")
    section, _, field_name = key.strip().partition(".")
    if not sep or section not in _SECTIONS or not field_name:
        raise ConfigError(f"--set {item!r}: expected section.key=value with section in {', '.join(_SECTIONS)}")
    valid = [f.name for f in fields(_SECTIONS[section])]
    if field_name not in valid:
        raise ConfigError(
            f"--set {item!r}: unknown key {key!r}; valid keys: {', '.join(f'{section}.{v}' for v in valid)}"
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word such as bf16
    record.setdefault(section, {})[field_name] = value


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
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint in (int, float, str) and not isinstance(value, hint) or isinstance(value, bool) and hint is not bool:
        raise ConfigError(f"{source}: {key} must be {hint.__name__}, got {value!r}")
    return value


def _positive(obj: object, name: str) -> None:
    value = getattr(obj, name)
    section = {v: k for k, v in _SECTIONS.items()}.get(type(obj), type(obj).__name__)
    if value <= 0:
        raise ConfigError(f"{section}.{name} must be > 0, got {value}")
