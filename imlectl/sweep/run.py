"""`imlectl sweep` end to end: check the spec, hold the sweep folder, run setup then jobs on Ray, write results."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from rich.console import Console

from imlectl.artifacts import check_output
from imlectl.artifacts.atomic import writer_lock
from imlectl.errors import ConfigError, ImlectlError
from imlectl.sweep.plan import Plan, Unit, plan_sweep
from imlectl.sweep.results import SWEEP_KIND, job_row, start_sweep, write_results
from imlectl.sweep.runner import Runner
from imlectl.sweep.spec import Spec, load_spec
from imlectl.sweep.view import Entry, SweepView

INSTALL_HINT = "pip install -e '.[cluster]'"


@dataclass(frozen=True)
class SweepOutcome:
    """How a sweep ended: its jobs' entries, the results file (None when a setup stage failed)."""

    entries: list[Entry]
    results: Path | None

    @property
    def failed(self) -> list[Entry]:
        return [entry for entry in self.entries if entry.state == "failed"]


def import_ray() -> ModuleType:
    """Ray, or one ImlectlError line saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ImlectlError(f"imlectl sweep runs on Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def sweep(
    spec_path: Path,
    out: Path,
    console: Console,
    address: str | None = None,
    seeds: int | None = None,
    cpus: int | None = None,
    executable: Path | None = None,
) -> SweepOutcome:
    """Run the sweep of `spec_path` under `out` (Ray starts at the first unit to run); the caller prints the outcome."""
    spec = load_spec(spec_path, seeds)
    plan = plan_sweep(spec, out)
    if executable is not None and not executable.is_file():
        raise ConfigError(f"`imlectl` {executable}: no such file")
    if cpus is not None and (cpus < 1 or address is not None):
        raise ConfigError(f"`cpus` {cpus}: a count >= 1, for the local Ray only (not with `address`)")
    check_output(out, SWEEP_KIND)
    ray = import_ray()
    with writer_lock(out):
        check_output(out, SWEEP_KIND)
        out.mkdir(parents=True, exist_ok=True)
        start_sweep(out, spec)

        def start() -> None:
            ray.init(
                address=address,
                num_cpus=cpus,
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.ERROR,
            )
            _check_resources(ray, spec, plan, local=address is None)

        try:
            with SweepView(console) as view:
                runner = Runner(ray, view, None if executable is None else str(executable.absolute()), start)
                for phase in plan.setup:
                    entries = runner.run(phase)
                    if any(entry.state == "failed" for entry in entries):
                        return SweepOutcome(entries, None)
                entries = runner.run(plan.jobs)
        finally:
            if ray.is_initialized():
                ray.shutdown()
        rows = [
            job_row(spec, e.unit, e.error if e.state == "failed" else None, e.log, e.attempts, e.state == "reused")
            for e in entries
        ]
        return SweepOutcome(entries, write_results(out, spec, rows))


def _check_resources(ray: ModuleType, spec: Spec, plan: Plan, local: bool) -> None:
    """On the local Ray, refuse a unit that asks for more CPUs or GPUs than the machine has: it would wait forever."""
    if not local:
        return
    have = ray.cluster_resources()
    units: list[Unit] = [unit for phase in plan.setup for unit in phase] + plan.jobs
    for unit in units:
        if unit.cpus > have.get("CPU", 0) or unit.gpus > have.get("GPU", 0):
            raise ConfigError(
                f"{spec.path}: {unit.id} asks for {unit.cpus:g} CPU(s) and {unit.gpus:g} GPU(s); the local Ray has "
                f"{have.get('CPU', 0):g} and {have.get('GPU', 0):g} (lower [resources], or pass `address`)"
            )
