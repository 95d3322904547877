"""`imlectl eval`'s options by domain (imlectl/evaluation/options.py): who takes what, the defaults shown."""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

import pytest
import typer

from imlectl.cli.evaluate import evaluate
from imlectl.cli.flags import flag
from imlectl.cli.options import FASTEST
from imlectl.errors import ConfigError
from imlectl.evaluation.options import (
    LocomotionOptions,
    Maze2DOptions,
    NavigationOptions,
    task_options,
)


def test_each_task_takes_its_domain_options_and_refuses_the_others() -> None:
    assert task_options("maze2d-medium", {"episodes": 3, "multi_task": True}) == Maze2DOptions(3, True)
    loco = task_options("hopper", {"value": Path("v"), "max_steps": 10, "scenes": None, "cost": ()})
    assert loco == LocomotionOptions(value=Path("v"), max_steps=10)  # None and empty: not given
    ucy = task_options("ucy", {"data": Path("w"), "mppi": ("temperature=5",), "candidates": 8})
    assert ucy == NavigationOptions(data=Path("w"), mppi=("temperature=5",), candidates=8)
    with pytest.raises(
        ConfigError, match=re.escape("`scenes` is a navigation (`task` ucy) option; `task` maze2d-umaze")
    ):
        task_options("maze2d-umaze", {"scenes": 3})
    with pytest.raises(ConfigError, match="`episodes` is a Maze2D and locomotion option; `task` ucy"):
        task_options("ucy", {"episodes": 3})
    with pytest.raises(ConfigError, match="`multi_task` is a Maze2D option; `task` hopper"):
        task_options("hopper", {"multi_task": True})
    with pytest.raises(ConfigError, match="unknown `task` 'x'; known tasks: maze2d-umaze"):
        task_options("x", {})


def test_the_help_shows_the_domain_defaults() -> None:
    """The CLI's domain options default to None (not given); the defaults their help shows are the dataclasses'."""
    app = typer.Typer()
    app.command()(evaluate)
    params = typer.main.get_command(app).params
    shown = {p.name: p.show_default for p in params if isinstance(p.show_default, str) and p.show_default != FASTEST}
    defaults = {f.name: f.default for cls in (Maze2DOptions, LocomotionOptions, NavigationOptions) for f in fields(cls)}
    assert len(shown) == 7 and all(str(defaults[name]) == value for name, value in shown.items())
    assert {p.name for p in params if p.show_default == FASTEST} == {"graph", "layout", "dtype"}  # the rule's
    assert all(flag(name) in p.opts for p in params for name in shown if p.name == name)


def test_bench_modes_show_their_defaults() -> None:
    """`imlectl bench`: the planning and training options default to None; the defaults shown are the modes'."""
    from imlectl.cli.bench import BENCH_MODES, bench

    app = typer.Typer()
    app.command()(bench)
    params = typer.main.get_command(app).params
    shown = {p.name: p.show_default for p in params if isinstance(p.show_default, str) and p.show_default != FASTEST}
    defaults = {f.name: f.default for cls in BENCH_MODES.values() for f in fields(cls)}
    assert len(shown) == 9 and all(str(defaults[name]) == value for name, value in shown.items())
    assert {p.name for p in params if p.show_default == FASTEST} == {"graph", "layout", "dtype"}  # None: the rule's
