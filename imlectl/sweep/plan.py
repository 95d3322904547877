"""A spec expanded into units of work: each setup stage once per combination of its axes, then one job per grid point.

Folder layout under the sweep folder SWEEP: `setup/NAME` (or `setup/NAME/AXIS=V,...`) per setup stage, and
`jobs/JOB/STAGE` per job stage, where JOB is the grid point's id, e.g. `preset=maze2d-umaze,seed=1`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imlectl.errors import ConfigError
from imlectl.sweep.spec import Spec, StageSpec, Value
from imlectl.sweep.template import TemplateError, render


@dataclass(frozen=True)
class StageRun:
    """One imlectl command of a unit: its arguments (without the executable) and its --out."""

    name: str
    args: tuple[str, ...]
    out: Path


@dataclass(frozen=True)
class Unit:
    """What one Ray task runs: stages in order, with the resources it asks for."""

    id: str
    point: dict[str, str | int | float]
    stages: tuple[StageRun, ...]
    cpus: float
    gpus: float


@dataclass(frozen=True)
class Plan:
    """The setup phases (each after the setup stages its units name, its units independent) and the jobs."""

    setup: list[list[Unit]]
    jobs: list[Unit]


def point_id(point: dict[str, Any]) -> str:
    """`axis=value,...` in the grid's axis order."""
    return ",".join(f"{axis}={value}" for axis, value in point.items())


def plan_sweep(spec: Spec, sweep: Path) -> Plan:
    """Every unit of the sweep with its commands rendered; a template error is one ConfigError line."""
    sweep = Path(sweep).absolute()
    levels: dict[str, int] = {}  # a setup stage runs after the setup stages its commands name
    phases: dict[int, list[Unit]] = {}
    for stage in spec.setup:
        used: set[str] = set()
        units = [_setup_unit(spec, sweep, stage, point, used) for point in _points(spec, stage.over)]
        levels[stage.name] = 1 + max((levels[name] for name in used if name in levels), default=-1)
        phases.setdefault(levels[stage.name], []).extend(units)
    jobs = [_job(spec, sweep, point) for point in _points(spec, tuple(spec.grid))]
    return Plan([phases[level] for level in sorted(phases)], jobs)


def setup_out(sweep: Path, stage: StageSpec, point: dict[str, Value]) -> Path:
    """Where a setup stage writes for the values of its axes."""
    folder = sweep / "setup" / stage.name
    return folder / point_id(_names(point)) if stage.over else folder


def _points(spec: Spec, axes: tuple[str, ...]) -> Iterator[dict[str, Value]]:
    """The combinations of `axes`' values, the last axis fastest, in the grid's axis order."""
    ordered = [axis for axis in spec.grid if axis in axes]
    for values in itertools.product(*(spec.grid[axis] for axis in ordered)):
        yield dict(zip(ordered, values, strict=True))


def _names(point: dict[str, Value]) -> dict[str, str | int | float]:
    return {axis: value.name for axis, value in point.items()}


def _context(spec: Spec, sweep: Path, point: dict[str, Value], cpus: float, gpus: float) -> dict[str, Any]:
    """The names a template at `point` may use: [vars], the point's axes and variables, setup outputs, resources."""
    context: dict[str, Any] = dict(spec.variables)
    for axis, value in point.items():
        context[axis] = value.name
        context |= value.variables
    for stage in spec.setup:
        if set(stage.over) <= set(point):
            context[stage.name] = setup_out(sweep, stage, {axis: point[axis] for axis in stage.over})
    return context | {"sweep": sweep, "cpus": _number(cpus), "gpus": _number(gpus)}


def _setup_unit(spec: Spec, sweep: Path, stage: StageSpec, point: dict[str, Value], used: set[str]) -> Unit:
    cpus, gpus = spec.cpus if stage.cpus is None else stage.cpus, spec.gpus if stage.gpus is None else stage.gpus
    context = _context(spec, sweep, point, cpus, gpus)
    later = [s.name for s in spec.setup[spec.setup.index(stage) :]]
    context = {name: value for name, value in context.items() if name not in later}
    out = setup_out(sweep, stage, point)
    unit_id = f"setup {stage.name}" + (f" {point_id(_names(point))}" if point else "")
    args = _render(spec, f"[[setup]] {stage.name}", stage.run, context | {"out": out}, used)
    run = StageRun(stage.name, args, out)
    return Unit(unit_id, _names(point), (run,), cpus, gpus)


def _job(spec: Spec, sweep: Path, point: dict[str, Value]) -> Unit:
    job_id = point_id(_names(point))
    folder = sweep / "jobs" / job_id
    context = _context(spec, sweep, point, spec.cpus, spec.gpus) | {s.name: folder / s.name for s in spec.stages}
    runs = tuple(
        StageRun(
            s.name,
            _render(spec, f"[[stage]] {s.name} ({job_id})", s.run, context | {"out": folder / s.name}),
            folder / s.name,
        )
        for s in spec.stages
    )
    return Unit(job_id, _names(point), runs, spec.cpus, spec.gpus)


def _render(
    spec: Spec, where: str, template: str, context: dict[str, Any], used: set[str] | None = None
) -> tuple[str, ...]:
    try:
        return tuple(render(template, context, used))
    except TemplateError as exc:
        raise ConfigError(f"{spec.path}: {where}: {exc}") from None


def _number(value: float) -> int | float:
    return int(value) if float(value).is_integer() else value
