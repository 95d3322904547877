"""Options grouped by domain or mode (`eval` by task domain, `bench` plan or train): one frozen dataclass per
group, the one place that says which option the group takes and what it defaults to."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

from imlectl.errors import ConfigError

Group = TypeVar("Group")


def given_options(
    chosen: str,
    groups: Mapping[str, type[Group]],
    given: Mapping[str, Any],
    where: str,
    hints: Mapping[str, str] | None = None,
) -> Group:
    """Group `chosen` of `groups` built from the options given (name -> value; None, False or (): not given).

    ConfigError for an option given that the chosen group does not take, naming it by its config key (the field
    name, in backticks: imlectl/errors.py), the groups that take it, `where` (e.g. "`task` maze2d-umaze") and the
    option's hint if `hints` has one (what to use instead).
    """
    options = groups[chosen]
    takes = {f.name for f in fields(options)}  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for name, value in given.items():
        if value is None or value is False or value == ():
            continue
        if name not in takes:
            owners = [group for group, cls in groups.items() if name in {f.name for f in fields(cls)}]  # type: ignore[arg-type]
            hint = f" ({hints[name]})" if hints and name in hints else ""
            raise ConfigError(f"`{name}` is a {' and '.join(owners)} option; {where} does not take it{hint}")
        values[name] = value
    return options(**values)
