"""The artifact kinds: one `ArtifactKind` record per `manifest.json` kind, registered by the module that writes it.

`OWNERS` lists those modules; `registered_kinds` imports them all, so it holds every kind. The functions
named by dotted path ("module:function": an inspector, a legacy resolver) are imported only when used, so
this module imports nothing above `imlectl.artifacts`.

A legacy kind is a kind name older artifacts carry that no writer writes any more: `LEGACY_KINDS` maps it to
the function that tells, from the manifest's config, the current kind it is read as (`current_kind`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from imlectl.artifacts.manifest import Manifest

Inspector = Callable[[Path, "Manifest"], None]

# every module that registers a kind, lowest layer first
OWNERS: Final[tuple[str, ...]] = (
    "imlectl.datasets.d4rl.schema",
    "imlectl.datasets.windows",
    "imlectl.datasets.eth_ucy.raw",
    "imlectl.datasets.eth_ucy.prepare",
    "imlectl.control.weights_artifact",
    "imlectl.models.checkpoint",
    "imlectl.evaluation.kinds",
    "imlectl.evaluation.bench_results",
    "imlectl.diagnostics.generator",
    "imlectl.sweep.results",
    "imlectl.reports.markdown",
)
# legacy kind -> "module:function" taking the manifest's config, returning the current kind or None (unknown)
LEGACY_KINDS: Final[dict[str, str]] = {"evaluation": "imlectl.evaluation.kinds:legacy_evaluation_kind"}


@dataclass(frozen=True)
class ArtifactKind:
    """One artifact kind: its `manifest.json` name, the schema version its writer writes, a one-line description,
    and optionally the "module:function" that `imlectl data inspect` calls with (path, manifest) after the
    generic part."""

    name: str
    schema_version: int
    description: str
    inspector: str | None = None

    def load_inspector(self) -> Inspector | None:
        """The inspector function, imported now; None when the kind has none."""
        return None if self.inspector is None else _resolve(self.inspector)


_KINDS: dict[str, ArtifactKind] = {}


def register_kind(kind: ArtifactKind) -> ArtifactKind:
    """Add `kind` to the registry (once per name; a legacy name is refused) and return it."""
    if kind.name in LEGACY_KINDS or _KINDS.get(kind.name, kind) != kind:
        raise ValueError(f"artifact kind {kind.name!r} is registered twice")
    _KINDS[kind.name] = kind
    return kind


def registered_kinds() -> dict[str, ArtifactKind]:
    """Every kind, by name: the owners in `OWNERS` are imported first."""
    for module in OWNERS:
        importlib.import_module(module)
    return dict(_KINDS)


def artifact_kind(name: str) -> ArtifactKind | None:
    """The record of current kind `name`, or None when no owner registers it."""
    return _KINDS.get(name) or registered_kinds().get(name)


def current_kind(kind: str, config: Mapping[str, Any]) -> str:
    """The kind a manifest of `kind` with `config` is read as: the current kind a legacy kind's config maps to,
    else `kind` itself (a legacy manifest whose config fits no current kind keeps its legacy name)."""
    if kind not in LEGACY_KINDS:
        return kind
    return _resolve(LEGACY_KINDS[kind])(config) or kind


def _resolve(dotted: str) -> Any:
    module, _, name = dotted.partition(":")
    return getattr(importlib.import_module(module), name)
