"""Planners by name, for `imlectl eval --planner` and `imlectl bench --planners`.

The planners of this package are in `PLANNERS` from the start; a module of a layer above registers its own
(`register_planner`) beside the code its factory needs, and `OWNERS` names those modules, which
`registered_planners` imports (by name, when the table is first read, so this module imports nothing above
imlectl.planners). `imle-onnx`, the IMLE planner on ONNX Runtime (docs/deploy.md), is registered by
imlectl/export/onnx.py for Maze2D and navigation: from an exported `.onnx` file it runs without torch
(`build_planner` builds it here, imlectl/planners/onnx_nav.py `load_onnx_planner`: the Maze2D generator's planner,
imlectl/planners/onnx_runtime.py, or a navigation run's whole plan, imlectl/planners/onnx_nav.py, by the file's
metadata); from a run folder or a torch network the generator (a navigation run: its `imle` plan) is exported in
memory first (needs the deploy extra either way).
One name per planner across domains: `imle` and `cfm` plan Maze2D and navigation alike, the class chosen by the
checkpoint (one trained on eth-ucy-windows records its navigation facts). `cfm-nav`, the navigation CFM
planner's older name, is an alias of `cfm` (`PLANNER_ALIASES`, from the families' specs in imlectl/families.py):
it builds the same planner, and listings show it as an alias.
`runtime.dtype` int8 (an `int8` planner: the navigation `imle` and `imle-mppi`) runs the generator's forward on
its int8 graph (imlectl/planners/int8.py), calibrated on `calibration`, the run's training windows
(imlectl/planners/nav_int8.py); the locomotion imle planner's int8 networks are imlectl/planners/locomotion.py's.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import torch
from torch import nn

from imlectl.control.nav_cost import NavCostConfig
from imlectl.devices import resolve_device
from imlectl.errors import ConfigError
from imlectl.families import PLANNER_ALIASES, canonical_planner
from imlectl.models.checkpoint import CheckpointInfo
from imlectl.models.precision import INT8, set_precision
from imlectl.models.registry import load_model
from imlectl.models.runtime import DEFAULT_RUNTIME, Runtime
from imlectl.models.unet import set_layout
from imlectl.planners.base import Planner
from imlectl.planners.cfm import CFMPlanner
from imlectl.planners.cfm_nav import CFMMPPIPlanner, CFMNavPlanner
from imlectl.planners.cobl import CoBLMPPIPlanner, CoBLPlanner
from imlectl.planners.diffuser import DiffuserPlanner
from imlectl.planners.imle import IMLEPlanner
from imlectl.planners.imle_nav import IMLEMPPIPlanner, NavIMLEPlanner, navigation_facts, proposal_mppi
from imlectl.planners.int8 import DEFAULT_CALIBRATION_WINDOWS, Int8Network, calibrated_network
from imlectl.planners.mppi import MPPIPlanner, gaussian_mppi
from imlectl.planners.mppi_config import MPPIConfig, mppi_config
from imlectl.planners.nav_int8 import nav_calibration
from imlectl.planners.onnx_nav import check_onnx_runtime, load_onnx_planner
from imlectl.planners.straight import StraightPlanner

MAZE2D: Final[str] = "maze2d"  # the domains a planner plans for (PlannerSpec.domains)
NAVIGATION: Final[str] = "navigation"


def _imle_planner(
    model: nn.Module,
    info: CheckpointInfo,
    num_candidates: int,
    graph: str = "eager",
    cost: NavCostConfig | None = None,
    int8: Int8Network | None = None,
) -> Planner:
    """The Maze2D IMLE planner, or the navigation one for a checkpoint trained on eth-ucy-windows (with `int8`,
    its generator's int8 forward)."""
    if info.navigation is not None:
        return NavIMLEPlanner(model, info, num_candidates, cost, graph=graph, int8=int8)
    if cost is not None or int8 is not None:
        navigation_facts(info)  # ConfigError: not a navigation model
    return IMLEPlanner(model, info, num_candidates, graph=graph)


def _cfm_planner(
    model: nn.Module, info: CheckpointInfo, num_candidates: int, cost: NavCostConfig | None = None
) -> Planner:
    """The Maze2D CFM planner (inpainting), or the navigation one (guided Euler) for a navigation checkpoint."""
    if info.navigation is not None:
        return CFMNavPlanner(model, info, num_candidates, cost)
    if cost is not None:
        navigation_facts(info)  # ConfigError: not a navigation model
    return CFMPlanner(model, info, num_candidates)


@dataclass(frozen=True)
class PlannerSpec:
    """What a planner name builds and what it can do: the one table every caller asks."""

    name: str
    families: tuple[str, ...]  # checkpoint families it plans with; () for planners that need no checkpoint
    # factory(model, info, num_candidates[, graph=][, cost=][, mppi=][, int8=]): graph where compiled_graph, cost
    # for navigation planners, mppi (an MPPIConfig) where `mppi` is set, int8 (an Int8Network) where `int8`
    factory: Callable[..., Planner]
    domains: tuple[str, ...]  # the problems it plans: MAZE2D and / or NAVIGATION
    compiled_graph: bool = False  # its network can run as a compiled graph (graph "compiled"), else eagerly
    device: bool = False  # its network can run on another device (imlectl/devices.py)
    onnx: bool = False  # it also loads an exported .onnx file (float32, channels-first)
    mppi: Callable[[], MPPIConfig] | None = None  # its default MPPI settings, where it refines with MPPI
    int8: bool = False  # its navigation generator can run on its int8 graph (`runtime.dtype` int8, `calibration`)

    @property
    def needs_checkpoint(self) -> bool:
        return bool(self.families)

    @property
    def refines_proposals(self) -> bool:
        """MPPI refines a generator's proposals (by the rule `mppi.proposals`), not one nominal plan."""
        return self.mppi is not None and self.needs_checkpoint

    @property
    def torch_network(self) -> bool:
        """Whether it runs a torch network, whose layout can be chosen (not straight, mppi or ONNX)."""
        return self.needs_checkpoint and not self.onnx


def _checkpoint_free(factory: Callable[..., Planner]) -> Callable[..., Planner]:
    return lambda model, info, num_candidates, **options: factory(num_candidates=num_candidates, **options)


PLANNERS: dict[str, PlannerSpec] = {
    spec.name: spec
    for spec in (
        PlannerSpec(
            "imle", ("imle",), _imle_planner, (MAZE2D, NAVIGATION), compiled_graph=True, device=True, int8=True
        ),
        PlannerSpec("diffuser", ("diffusion",), DiffuserPlanner, (MAZE2D,)),
        PlannerSpec("cfm", ("cfm",), _cfm_planner, (MAZE2D, NAVIGATION)),
        PlannerSpec(
            "imle-mppi",
            ("imle",),
            IMLEMPPIPlanner,
            (NAVIGATION,),
            compiled_graph=True,
            device=True,
            mppi=proposal_mppi,
            int8=True,
        ),
        PlannerSpec("cobl", ("diffusion",), CoBLPlanner, (NAVIGATION,)),
        PlannerSpec("cobl-mppi", ("diffusion",), CoBLMPPIPlanner, (NAVIGATION,), mppi=proposal_mppi),
        PlannerSpec("cfm-mppi", ("cfm",), CFMMPPIPlanner, (NAVIGATION,), mppi=proposal_mppi),
        PlannerSpec("straight", (), _checkpoint_free(StraightPlanner), (NAVIGATION,)),
        PlannerSpec("mppi", (), _checkpoint_free(MPPIPlanner), (NAVIGATION,), mppi=gaussian_mppi),
    )
}


# The modules that register planners of their own (imported by registered_planners)
OWNERS: Final[tuple[str, ...]] = ("imlectl.export.onnx",)


def register_planner(spec: PlannerSpec) -> PlannerSpec:
    """Add `spec` to the table (an owner's planner, listed in OWNERS); ValueError for a name taken by another."""
    if PLANNERS.get(spec.name, spec) is not spec:
        raise ValueError(f"planner {spec.name!r} registered twice")
    PLANNERS[spec.name] = spec
    return spec


def registered_planners() -> dict[str, PlannerSpec]:
    """Every planner, by name: this package's, then those of the owners in OWNERS (imported first)."""
    for module in OWNERS:
        importlib.import_module(module)
    return PLANNERS


def planners_for(domain: str) -> tuple[str, ...]:
    """The planner names that plan `domain` (MAZE2D or NAVIGATION), in the registry's order (no aliases)."""
    return tuple(name for name, spec in registered_planners().items() if domain in spec.domains)


def planner_listing(names: Sequence[str]) -> str:
    """`names` comma-separated, each followed by its aliases: "imle, cfm (alias cfm-nav)"."""

    def listed(name: str) -> str:
        aliases = [alias for alias, target in PLANNER_ALIASES.items() if target == name]
        return f"{name} (alias {', '.join(aliases)})" if aliases else name

    return ", ".join(map(listed, names))


def planner_spec(name: str) -> PlannerSpec:
    """The spec of planner `name` or of the planner an alias names; ConfigError for an unknown name, listing the
    known ones."""
    planners = registered_planners()
    spec = planners.get(canonical_planner(name))
    if spec is None:
        raise ConfigError(f"unknown `planner` {name!r}; known planners: {planner_listing(list(planners))}")
    return spec


def _names(where: Callable[[PlannerSpec], bool], sep: str = ", ") -> str:
    """The names of the planners `where` holds for, in the registry's order."""
    return sep.join(name for name, spec in registered_planners().items() if where(spec))


def build_planner(
    name: str,
    checkpoint: Path | None,
    num_candidates: int | None = None,
    runtime: Runtime = DEFAULT_RUNTIME,
    *,
    cost: NavCostConfig | None = None,
    mppi: Sequence[str] = (),
    calibration: Path | None = None,
    calibration_seed: int = 0,
) -> Planner:
    """Load `checkpoint` and wrap it in planner `name`; the checkpoint's family must suit the planner.

    `runtime` says how the network runs (imlectl/models/runtime.py): dtype "bf16" casts its weights to bfloat16
    (fast on CPUs with AMX), and planners cast their inputs to the weights' dtype and their outputs back to
    float32; "mixed" keeps float32 and multiplies the wide convolutions in bfloat16 (time-major layout only).
    Graph "compiled" runs the network of a `compiled_graph` planner through torch.compile (others run eagerly
    whatever it says); the layout is the network's memory layout (imlectl/models/unet.py); device "cuda" runs
    the network of a `device` planner on the GPU. A `.onnx` checkpoint (from `imlectl export onnx`) goes to an
    ONNX planner as it is, without torch. Planners that need no checkpoint (straight, mppi) take `checkpoint`
    None and ignore a given one. A navigation planner is built complete with `cost` (None: the default weights)
    and `mppi`, `name=value` changes to its default MPPI settings (PlannerSpec.mppi). Dtype "int8" (an `int8`
    planner) runs the generator's forward on its int8 graph, calibrated on DEFAULT_CALIBRATION_WINDOWS train
    windows of the eth-ucy-windows artifact `calibration` drawn with `calibration_seed` (`nav_calibration`).
    """
    spec = planner_spec(name)
    _check_int8(spec, runtime, calibration is not None)
    if not spec.needs_checkpoint:
        _check_options(spec, num_candidates, runtime)
        return spec.factory(None, None, num_candidates, **_options(spec, runtime, cost, mppi))
    if checkpoint is None:
        only = _names(lambda s: not s.needs_checkpoint)
        raise ConfigError(f"`planner` {name} needs `checkpoint` (only {only} run without one)")
    if Path(checkpoint).suffix == ".onnx":
        if not spec.onnx:
            onnx = _names(lambda s: s.onnx, " or ")
            raise ConfigError(f"{checkpoint}: an ONNX file; it runs with `planner` {onnx}")
        _check_options(spec, num_candidates, runtime)
        threads = torch.get_num_threads()
        return load_onnx_planner(name, Path(checkpoint), num_candidates, threads=threads, cost=cost, mppi=mppi)
    model, info = load_model(checkpoint)
    _check_int8(spec, runtime, calibration is not None, info)
    int8 = None
    if calibration is not None:
        _check_family(spec, info, str(checkpoint))  # before the quantization, which takes seconds
        inputs = nav_calibration(calibration, info, model.latent_dim, DEFAULT_CALIBRATION_WINDOWS, calibration_seed)
        int8 = calibrated_network(model, inputs)
    return wrap_model(
        name, model, info, num_candidates, runtime, source=str(checkpoint), cost=cost, mppi=mppi, int8=int8
    )


def wrap_model(
    name: str,
    model: nn.Module,
    info: CheckpointInfo,
    num_candidates: int | None = None,
    runtime: Runtime = DEFAULT_RUNTIME,
    source: str = "model",
    *,
    cost: NavCostConfig | None = None,
    mppi: Sequence[str] = (),
    int8: Int8Network | None = None,
) -> Planner:
    """Planner `name` around an already built network (trained, or with random weights for benchmarks); dtype
    "int8" runs its generator's forward on `int8`, that network's int8 graph (imlectl/planners/int8.py)."""
    spec = planner_spec(name)
    _check_int8(spec, runtime, int8 is not None, info)
    _check_options(spec, num_candidates, runtime)
    model = set_precision(model, runtime.dtype, runtime.torch_device)
    set_layout(model, runtime.layout)
    _check_family(spec, info, source)
    options = _options(spec, runtime, cost, mppi)
    if int8 is not None:
        options["int8"] = int8
    return spec.factory(model, info, num_candidates or info.run.plan.num_candidates, **options)


def _options(spec: PlannerSpec, runtime: Runtime, cost: NavCostConfig | None, mppi: Sequence[str]) -> dict[str, Any]:
    """The factory's keyword arguments besides the network: graph, navigation cost, MPPI settings."""
    options: dict[str, Any] = {"graph": runtime.graph} if spec.compiled_graph else {}
    if cost is not None:
        if NAVIGATION not in spec.domains:
            raise ConfigError(f"`cost` weighs navigation plans; `planner` {spec.name} plans Maze2D")
        options["cost"] = cost
    if mppi:
        options["mppi"] = _mppi_settings(spec, mppi)
    return options


def _mppi_settings(spec: PlannerSpec, overrides: Sequence[str]) -> MPPIConfig:
    """The planner's default MPPI settings with `name=value` overrides; ConfigError where they do not apply."""
    if spec.mppi is None:
        raise ConfigError(f"`mppi` sets MPPI's refinement; `planner` {spec.name} has none")
    keys = {item.partition("=")[0].strip() for item in overrides}
    if not spec.needs_checkpoint and "num_samples" in keys:
        raise ConfigError(f"`mppi.num_samples`: the {spec.name} planner's samples per plan are `num_candidates`")
    if "proposals" in keys and not spec.refines_proposals:
        proposing = _names(lambda s: s.refines_proposals)
        raise ConfigError(f"`mppi.proposals`: `planner` {spec.name} refines no proposals ({proposing} do)")
    return mppi_config(spec.mppi(), list(overrides))


def _check_family(spec: PlannerSpec, info: CheckpointInfo, source: str) -> None:
    """ConfigError for a checkpoint (`source`) whose model family planner `spec` cannot wrap."""
    if info.family not in spec.families:
        needs = ", ".join(spec.families)
        raise ConfigError(f"{source}: a {info.family} checkpoint; planner {spec.name!r} needs one of: {needs}")


def _check_int8(spec: PlannerSpec, runtime: Runtime, calibrated: bool, info: CheckpointInfo | None = None) -> None:
    """ConfigError for int8 where planner `spec` (with a checkpoint `info`: of that run) has no int8 network, int8
    without calibration inputs, or calibration inputs without int8 (`calibrated`)."""
    int8 = runtime.dtype == INT8
    if int8 and (not spec.int8 or (info is not None and info.navigation is None)):
        raise ConfigError(
            f"planner {spec.name!r} has no int8 networks here: `runtime.dtype` int8 is for navigation "
            f"{_names(lambda s: s.int8)}, the locomotion imle planner (`task` hopper, walker2d, halfcheetah; bench "
            "`task` loco), or an ONNX file's: export it with `quantize` int8 and run it with `planner` imle-onnx "
            "(docs/deploy.md)"
        )
    if int8 and info is not None and not calibrated:
        raise ConfigError("`runtime.dtype` int8 needs `calibration`, the navigation run's training windows")
    if calibrated and not int8:
        raise ConfigError(f"`calibration` calibrates `runtime.dtype` int8; the network runs {runtime.dtype}")


def _check_options(spec: PlannerSpec, num_candidates: int | None, runtime: Runtime) -> None:
    """ConfigError for a runtime or candidate count that planner `spec` cannot run with."""
    name, device, layout = spec.name, runtime.device, runtime.layout
    resolve_device(device)  # CUDA asked for and not usable: said before what the planner supports
    if device != "cpu" and not spec.device:
        on_device = _names(lambda s: s.device)
        raise ConfigError(f"planner {name!r} runs on the CPU only; `runtime.device` {device} works for {on_device}")
    if spec.onnx:
        check_onnx_runtime(name, runtime.dtype, layout, device)
    if num_candidates is not None and num_candidates <= 0:
        raise ConfigError(f"`num_candidates` must be > 0, got {num_candidates}")
