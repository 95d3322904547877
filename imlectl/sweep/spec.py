"""The sweep spec (TOML): variables, a grid of axes, shared setup stages, the job's stages, resources, report.

Every error is one ConfigError line that names the spec file and what is wrong (docs/scale.md, "Sweeps on Ray").
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imlectl.errors import ConfigError

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
VALUE_NAME = re.compile(r"[A-Za-z0-9._+-]+")  # a grid value's name, part of job ids and folder names
RESERVED = ("out", "sweep", "cpus", "gpus")  # names every template knows
RESULT_COLUMNS = ("job", "status", "attempts", "reused", "error", "log")  # the results table's own columns
_TOP_KEYS = {"description", "vars", "grid", "resources", "setup", "stage", "report"}
_STAGE_KEYS = {"name", "run"}
_SETUP_KEYS = _STAGE_KEYS | {"over", "cpus", "gpus"}
_REPORT_KEYS = {"stage", "over", "metrics"}


@dataclass(frozen=True)
class Value:
    """One value of a grid axis: its name (in job ids and `{axis}`) and the variables it brings along."""

    name: str | int | float
    variables: dict[str, Any]


@dataclass(frozen=True)
class StageSpec:
    """One imlectl command template; `over` (setup stages): the axes it runs once per combination of."""

    name: str
    run: str
    over: tuple[str, ...] = ()
    cpus: float | None = None
    gpus: float | None = None


@dataclass(frozen=True)
class Spec:
    """A sweep spec, checked."""

    path: Path
    description: str
    variables: dict[str, Any]
    grid: dict[str, list[Value]]
    setup: list[StageSpec]
    stages: list[StageSpec]
    cpus: float
    gpus: float
    result_stage: str
    over: str
    metrics: list[str]


def load_spec(path: Path, seeds: int | None = None) -> Spec:
    """Read and check a spec; `seeds` replaces the `seed` axis with 0..seeds-1."""
    path = Path(path)
    try:
        record = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such sweep spec") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return _Parser(path).spec(record, seeds)


class _Parser:
    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, message: str) -> ConfigError:
        return ConfigError(f"{self.path}: {message}")

    def spec(self, record: dict[str, Any], seeds: int | None) -> Spec:
        self.keys("the spec", record, _TOP_KEYS)
        grid = {axis: self.axis(axis, values) for axis, values in self.table(record, "grid").items()}
        if not grid:
            raise self.fail("[grid] names no axis; give at least one, e.g. seed = [0, 1]")
        if seeds is not None:
            if seeds < 1 or "seed" not in grid:
                raise self.fail(f"`seeds` {seeds}: needs a seed axis in [grid] and a count >= 1")
            grid["seed"] = [Value(seed, {}) for seed in range(seeds)]
        variables = self.table(record, "vars")
        for name, value in variables.items():
            self.variable(f"[vars] {name}", value)
        setup = [self.stage(item, _SETUP_KEYS, "[[setup]]", grid) for item in self.array(record, "setup")]
        stages = [self.stage(item, _STAGE_KEYS, "[[stage]]", grid) for item in self.array(record, "stage")]
        if not stages:
            raise self.fail("no [[stage]]: a job needs at least one stage, e.g. train then eval")
        self.unique_names(variables, grid, setup, stages)
        resources = self.table(record, "resources")
        self.keys("[resources]", resources, {"cpus", "gpus"})
        report = self.table(record, "report")
        self.keys("[report]", report, _REPORT_KEYS)
        result_stage = report.get("stage", stages[-1].name)
        if result_stage not in {s.name for s in stages}:
            raise self.fail(f"[report] stage {result_stage!r} is not a [[stage]] name")
        over = report.get("over", "seed")
        if over not in grid:
            raise self.fail(f"[report] over {over!r} is not a [grid] axis (axes: {', '.join(grid)})")
        metrics = report.get("metrics", ["score_mean"])
        if not (isinstance(metrics, list) and metrics and all(isinstance(m, str) for m in metrics)):
            raise self.fail("[report] metrics must be a non-empty list of summary column names")
        description = record.get("description", "")
        if not isinstance(description, str):
            raise self.fail("description must be a string")
        return Spec(
            path=self.path,
            description=description,
            variables=variables,
            grid=grid,
            setup=setup,
            stages=stages,
            cpus=self.resource("[resources] cpus", resources.get("cpus", 1)),
            gpus=self.resource("[resources] gpus", resources.get("gpus", 0)),
            result_stage=result_stage,
            over=over,
            metrics=metrics,
        )

    def keys(self, where: str, record: dict[str, Any], allowed: set[str]) -> None:
        unknown = sorted(set(record) - allowed)
        if unknown:
            raise self.fail(f"{where}: unknown key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})")

    def table(self, record: dict[str, Any], key: str) -> dict[str, Any]:
        value = record.get(key, {})
        if not isinstance(value, dict):
            raise self.fail(f"{key} must be a table, [{key}]")
        return value

    def array(self, record: dict[str, Any], key: str) -> list[dict[str, Any]]:
        value = record.get(key, [])
        if not (isinstance(value, list) and all(isinstance(item, dict) for item in value)):
            raise self.fail(f"{key} must be an array of tables, [[{key}]]")
        return value

    def axis(self, axis: str, values: Any) -> list[Value]:
        if not IDENTIFIER.fullmatch(axis):
            raise self.fail(f"[grid] axis {axis!r}: a name of letters, digits and _")
        if not isinstance(values, list) or not values:
            raise self.fail(f"[grid] {axis}: a non-empty list of values")
        parsed = [self.value(axis, value) for value in values]
        names = [str(v.name) for v in parsed]
        if len(set(names)) != len(names):
            raise self.fail(f"[grid] {axis}: a value appears twice")
        return parsed

    def value(self, axis: str, value: Any) -> Value:
        variables: dict[str, Any] = {}
        if isinstance(value, dict):
            variables = dict(value)
            value = variables.pop("name", None)
            for key, item in variables.items():
                if not IDENTIFIER.fullmatch(key):
                    raise self.fail(f"[grid] {axis}: variable {key!r} is not a name of letters, digits and _")
                self.variable(f"[grid] {axis} {value}: {key}", item)
        if isinstance(value, bool) or not isinstance(value, str | int | float):
            raise self.fail(f"[grid] {axis}: each value is a string, a number or a table with a name, got {value!r}")
        if not VALUE_NAME.fullmatch(str(value)):
            raise self.fail(f"[grid] {axis}: value {value!r} may hold only letters, digits and . _ + -")
        return Value(value, variables)

    def variable(self, where: str, value: Any) -> None:
        items = value if isinstance(value, list) else [value]
        if any(isinstance(item, bool) or not isinstance(item, str | int | float) for item in items):
            raise self.fail(f"{where}: a variable is a string, a number or a list of them")

    def stage(self, item: dict[str, Any], allowed: set[str], where: str, grid: dict[str, list[Value]]) -> StageSpec:
        self.keys(where, item, allowed)
        name, run = item.get("name"), item.get("run")
        if not (isinstance(name, str) and IDENTIFIER.fullmatch(name)):
            raise self.fail(f"{where}: each stage needs a name of letters, digits and _, got {name!r}")
        if not isinstance(run, str) or "{out}" not in run:
            raise self.fail(f"{where} {name}: run must be an imlectl command with --out {{out}}")
        over = item.get("over", [])
        if not isinstance(over, list) or any(not isinstance(axis, str) or axis not in grid for axis in over):
            raise self.fail(f"{where} {name}: over must list [grid] axes (axes: {', '.join(grid)})")
        cpus = None if "cpus" not in item else self.resource(f"{where} {name}: cpus", item["cpus"])
        gpus = None if "gpus" not in item else self.resource(f"{where} {name}: gpus", item["gpus"])
        return StageSpec(name, run.removeprefix("imlectl "), tuple(over), cpus, gpus)

    def resource(self, where: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
            raise self.fail(f"{where} must be a number >= 0, got {value!r}")
        return value

    def unique_names(
        self, variables: dict[str, Any], grid: dict[str, list[Value]], setup: list[StageSpec], stages: list[StageSpec]
    ) -> None:
        """Every template name means one thing: axes, their values' variables, [vars], stages, the reserved."""
        seen: dict[str, str] = {name: "reserved" for name in RESERVED + RESULT_COLUMNS}
        owners = [(name, "[vars]") for name in variables]
        owners += [(axis, "[grid]") for axis in grid]
        owners += [
            (key, f"[grid] {axis}") for axis, values in grid.items() for key in {k for v in values for k in v.variables}
        ]
        owners += [(s.name, "[[setup]]") for s in setup] + [(s.name, "[[stage]]") for s in stages]
        for name, owner in owners:
            if name in seen:
                raise self.fail(f"{owner}: the name {name!r} is taken ({seen[name]}); rename one")
            seen[name] = owner
