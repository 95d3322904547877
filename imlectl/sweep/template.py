"""Command templates: `{name}` replaced from a context, then split into arguments as a shell would.

A value is a number, a string (itself a template, so variables can build on each other), a list (each item one
argument, rendered and quoted: `["--set", "model.dim_mults=[1, 2]"]`) or a path (one argument).
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Mapping
from pathlib import Path
from typing import Any

NAME = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")
_MAX_DEPTH = 8  # variables that refer to variables, this deep at most (a cycle stops here)


class TemplateError(ValueError):
    """A template names an unknown variable, nests too deep, or does not split into arguments."""


def render(template: str, context: Mapping[str, Any], used: set[str] | None = None) -> list[str]:
    """The arguments of `template` with every `{name}` replaced from `context`; adds the names it used to `used`."""
    text = _substitute(template, context, 0, used=set() if used is None else used)
    try:
        return shlex.split(text)
    except ValueError as exc:
        raise TemplateError(f"{text!r} does not split into arguments ({exc})") from None


def _substitute(template: str, context: Mapping[str, Any], depth: int, used: set[str], raw: bool = False) -> str:
    """`template` with its names replaced: as shell text, or `raw` (the text of one argument, quoted later)."""
    if depth > _MAX_DEPTH:
        raise TemplateError(f"variables nest more than {_MAX_DEPTH} deep in {template!r} (a cycle?)")

    def value(match: re.Match[str]) -> str:
        name = match.group(1)
        if name not in context:
            raise TemplateError(f"unknown name {{{name}}} (known: {', '.join(sorted(context))})")
        used.add(name)
        return _text(context[name], context, depth, used, raw)

    return NAME.sub(value, template)


def _text(value: Any, context: Mapping[str, Any], depth: int, used: set[str], raw: bool) -> str:
    if isinstance(value, Path):
        return str(value) if raw else shlex.quote(str(value))
    if isinstance(value, str):
        return _substitute(value, context, depth + 1, used, raw)
    if isinstance(value, list):
        if raw:
            raise TemplateError("a list inside an item of a list: use its items in the outer list")
        return " ".join(shlex.quote(_text(item, context, depth + 1, used, raw=True)) for item in value)
    return str(value)
