"""Model families (`imlectl train --model`): one frozen `Family` spec per family, in one table, `FAMILIES`.

A spec says everything the layers need to know about a family: its config section and the rules it adds to a
`RunConfig` (the cIMLE selection rules are the imle family's alone), its network and its training objective,
whether it trains on navigation windows, the preset names it resolves to its own presets, the Maze2D preset a
random-weight `bench` network is built from, and its locomotion planner. The planners that plan with a family
are the planner registry's (`PlannerSpec.families`, imlectl/planners/registry.py); a family names here only
planner aliases it keeps from older names.

The spec is plain data and imports nothing above `imlectl.config` (no torch), so every layer, the CLI's help
included, can read it. The network and the objective are "module:attribute" paths, resolved by `resolve` in
the layer that calls them, and only into that layer's own package: `imlectl.models.registry` builds networks
from `Family.network` (a path under `imlectl.models`), `imlectl.training.families` objectives from
`Family.objective` (under `imlectl.training`); a path into another package is refused. So the imports stay
one-way, as docs/architecture.md says, and the family is still described in one place.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Final

from imlectl.config import RunConfig, resolve_preset
from imlectl.errors import ConfigError

Check = Callable[[RunConfig], None]


@dataclass(frozen=True)
class Family:
    """One model family: what `train --model NAME` trains, and how the layers build and check it."""

    name: str  # --model name, and CheckpointInfo.family
    section: str  # the RunConfig section that configures it: imle, diffusion, flow or value
    description: str  # one line, for help texts and docs
    network: str  # "module:attribute" under imlectl.models: CheckpointInfo -> nn.Module (untrained)
    # "module:attribute" under imlectl.training: (model, data, config section, batch size, shard) -> Objective
    objective: str
    objective_section: str = ""  # the section its objective reads; "" for `section` (value: diffusion's schedule)
    checks: tuple[Check, ...] = ()  # rules it adds to a RunConfig (ConfigError naming config keys)
    split_keys: tuple[str, ...] = ("train.batch_size",)  # sizes that must split evenly over data-parallel ranks
    resume_every: Callable[[RunConfig], int] | None = None  # optimizer steps between exactly-resumable checkpoints
    navigation: bool = False  # trains on navigation windows (eth-ucy-windows)
    navigation_film: bool = False  # there: its section must say inpaint false, film_condition true
    returns: bool = False  # regresses the windows' discounted returns (locomotion windows only)
    presets: Mapping[str, str] = field(default_factory=dict)  # preset name -> this family's preset of that name
    bench_preset: str | None = None  # the Maze2D preset a random-weight `bench` network of this family is built from
    locomotion_planner: str | None = None  # its `eval --task hopper|walker2d|halfcheetah` planner
    planner_aliases: Mapping[str, str] = field(default_factory=dict)  # older planner name -> its planner now

    def __post_init__(self) -> None:
        object.__setattr__(self, "presets", MappingProxyType(dict(self.presets)))
        object.__setattr__(self, "planner_aliases", MappingProxyType(dict(self.planner_aliases)))

    @property
    def config_section(self) -> str:
        """The section its objective reads."""
        return self.objective_section or self.section

    def validate(self, config: RunConfig) -> RunConfig:
        """`config` after this family's rules (ConfigError naming the config keys); returned for chaining."""
        for check in self.checks:
            check(config)
        return config

    def preset(self, name: str) -> str:
        """The preset `--model NAME --preset name` trains: the family's own one where it has one by that name."""
        return self.presets.get(name, name)

    def resumable_step_multiple(self, config: RunConfig) -> int:
        """Optimizer steps between the checkpoints a resumed run continues from exactly (1: every step)."""
        return self.resume_every(config) if self.resume_every else 1

    def check_navigation(self, config: RunConfig, source: str) -> None:
        """ConfigError unless this family, configured by `config`, trains on navigation windows."""
        if not self.navigation:
            trains = ", ".join(name for name, spec in FAMILIES.items() if spec.navigation)
            raise ConfigError(f"{source}: navigation windows train the {trains} families, not {self.name!r}")
        section = getattr(config, self.section)
        if self.navigation_film and (section.inpaint or not section.film_condition):
            # the trajectory is controls: nothing to inpaint, and the navigation context reaches the network by FiLM
            plain = config.task.name if config.task.name in self.presets else "nav-h20"
            raise ConfigError(
                f"{source}: {self.name} on navigation windows needs {self.section}.inpaint false and "
                f"{self.section}.film_condition true (preset {plain} of the {self.name} family, "
                f"{self.presets.get(plain, '')}); the nav-* presets are for the imle family only"
            )


def selection_boundary(config: RunConfig) -> int:
    """The smallest number of optimizer steps that ends on a cIMLE selection boundary (mini-batches a multiple
    of `imle.inner_steps`), where a checkpoint resumes exactly."""
    return config.imle.inner_steps // math.gcd(config.imle.inner_steps, config.train.accumulate)


def _imle_selection_rules(config: RunConfig) -> None:
    """cIMLE's own rules: checkpoints on selection boundaries, a selection set at least one mini-batch."""
    if (config.train.checkpoint_every * config.train.accumulate) % config.imle.inner_steps:
        raise ConfigError("train.checkpoint_every * train.accumulate must be a multiple of imle.inner_steps")
    if config.imle.select_size < config.train.batch_size:
        raise ConfigError("imle.select_size must be >= train.batch_size")


NAV_HORIZONS: Final = (20, 40, 80)  # the navigation presets' horizons (nav-h20 ... and each baseline's own)

FAMILIES: Final[Mapping[str, Family]] = MappingProxyType(
    {
        spec.name: spec
        for spec in (
            Family(
                "imle",
                "imle",
                "the cIMLE generator (paper Algorithm 1)",
                network="imlectl.models.imle:IMLEGenerator.from_info",
                objective="imlectl.training.imle_objective:CIMLEObjective",
                checks=(_imle_selection_rules,),
                split_keys=("train.batch_size", "imle.select_size"),
                resume_every=selection_boundary,
                navigation=True,
                bench_preset="maze2d-umaze",
                locomotion_planner="imle",
            ),
            Family(
                "diffusion",
                "diffusion",
                "Diffuser's denoiser (and CoBL's on navigation)",
                network="imlectl.models.diffusion:TemporalDenoiser.from_info",
                objective="imlectl.training.diffusion_objective:DiffusionObjective",
                navigation=True,
                navigation_film=True,
                presets={f"nav-h{h}": f"cobl-nav-h{h}" for h in NAV_HORIZONS},
                bench_preset="diffuser-maze2d-umaze",
                locomotion_planner="diffuser",
            ),
            Family(
                "cfm",
                "flow",
                "the conditional flow matching velocity field",
                network="imlectl.models.flow:TemporalVelocityField.from_info",
                objective="imlectl.training.flow_objective:FlowMatchingObjective",
                navigation=True,
                navigation_film=True,
                presets={f"nav-h{h}": f"cfm-nav-h{h}" for h in NAV_HORIZONS},
                bench_preset="cfm-maze2d-umaze",
                planner_aliases={"cfm-nav": "cfm"},
            ),
            Family(
                "value",
                "value",
                "Diffuser's trajectory value function (locomotion)",
                network="imlectl.models.value:ValueFunction.from_info",
                objective="imlectl.training.value_objective:ValueObjective",
                objective_section="diffusion",
                returns=True,
            ),
        )
    }
)


def family_spec(name: str) -> Family:
    """The spec of family `name`; ConfigError for an unknown one, listing the known ones."""
    if name not in FAMILIES:
        raise ConfigError(f"unknown model family {name!r}; known: {', '.join(FAMILIES)}")
    return FAMILIES[name]


def family_config(family: str, preset: str, overrides: list[str] | None = None) -> RunConfig:
    """The RunConfig `imlectl train --model family --preset preset --set ...` trains, checked by the family.

    The preset name may be the family's short name for its own preset (`--model cfm --preset nav-h20` is
    `cfm-nav-h20`); the full names work as before.
    """
    spec = family_spec(family)
    return spec.validate(resolve_preset(spec.preset(preset), overrides))


PLANNER_ALIASES: Final[Mapping[str, str]] = MappingProxyType(
    {alias: name for spec in FAMILIES.values() for alias, name in spec.planner_aliases.items()}
)


def canonical_planner(name: str) -> str:
    """The planner's one name: an alias (`cfm-nav`) as the planner it names (`cfm`), any other name unchanged.

    Readers of older artifacts, which record the alias, compare planners by this name.
    """
    return PLANNER_ALIASES.get(name, name)


def resolve(path: str, package: str) -> Any:
    """The object at "module:attribute.attribute" `path`, imported now; ValueError for a module outside `package`.

    A layer resolves only its own callables, so a family's spec never makes a lower layer import a higher one.
    """
    module, sep, attribute = path.partition(":")
    if not sep or not (module == package or module.startswith(f"{package}.")):
        raise ValueError(f"{path!r} is not a 'module:attribute' path under {package}")
    target: Any = importlib.import_module(module)
    for part in attribute.split("."):
        target = getattr(target, part)
    return target
