"""Shares for the worker pool tests (tests/evaluation/test_workers.py), in a module of their own: each spawned
worker imports it, and a light module starts faster than the test module with its fixtures."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

from imlectl.errors import ConfigError


def build() -> str:
    return "planner"


def echo(planner: str, *, only: list[int], progress: Callable[[int], None]) -> list[tuple[int, int]]:
    results = []
    for episode in only:
        results.append((episode, os.getpid()))
        progress(1)
    return results


def fail_on_three(planner: str, *, only: list[int], progress: Callable[[int], None]) -> list[int]:
    if 3 in only:
        raise ValueError("episode 3 is bad")
    return list(only)


def refuse(planner: str, *, only: list[int], progress: Callable[[int], None]) -> list[int]:
    raise ConfigError("no such scene")


def die(planner: str, *, only: list[int], progress: Callable[[int], None]) -> list[int]:
    if 1 in only:
        os._exit(3)
    return list(only)


def exit_quietly(planner: str, *, only: list[int], progress: Callable[[int], None]) -> list[int]:
    sys.exit(0)
