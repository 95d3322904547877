"""The error hierarchy. The CLI turns each of these into one red line and exit code 2.

A message names the config keys it is about in backticks, e.g. "`cost.radius` must be > 0, got -1" or
"unknown `planner` 'x'": the library knows config keys, not flags. `ImlectlError.keys` lists them, and the CLI
shows each key as the flag the user typed (imlectl/cli/flags.py: "--radius must be > 0, got -1").
"""

from __future__ import annotations

import re
from collections.abc import Callable

KEY = re.compile(r"`([a-z][a-z0-9_]*(?:\.[a-z][a-z0-9_]*)*)`")  # a config key as a message names it


class ImlectlError(Exception):
    """Base class of every error a user can cause and fix."""

    @property
    def keys(self) -> tuple[str, ...]:
        """The config keys the message names (in backticks), in order of appearance."""
        return tuple(KEY.findall(str(self)))

    def render(self, name: Callable[[str], str]) -> str:
        """The message with each config key shown as `name(key)` (the CLI: its flag)."""
        return KEY.sub(lambda match: name(match.group(1)), str(self))


class ConfigError(ImlectlError):
    """A preset, an override or an option value is invalid."""


class ArtifactError(ImlectlError):
    """An artifact folder is missing, of the wrong kind, or fails validation."""


class DataError(ImlectlError):
    """Input data (an HDF5 file, a download) is malformed."""
