"""The default rule: the fastest measured graph and layout where no flag says, and the record of who chose."""

from __future__ import annotations

import pytest

from imlectl.cpu_features import instruction_set
from imlectl.errors import ConfigError
from imlectl.models import fastest
from imlectl.models.fastest import choose_runtime


@pytest.fixture
def compiler(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "cpp_compiler", lambda: "/usr/bin/g++")


def test_with_a_compiler_the_rule_compiles_in_the_time_major_layout(compiler: None) -> None:
    runtime = choose_runtime("fp32", None, None, "cpu", has_graph=True)
    assert (runtime.graph, runtime.layout) == ("compiled", "time-major")
    why = f"C++ compiler /usr/bin/g++ ({instruction_set()})"
    assert runtime.record()["chosen_by"] == f"default rule: graph compiled, layout time-major; {why}"


def test_without_a_compiler_the_rule_runs_the_network_eagerly_channels_first() -> None:
    runtime = choose_runtime("fp32", None, None, "cpu", has_graph=True)  # tests/conftest.py: no compiler seen
    assert (runtime.graph, runtime.layout) == ("eager", "channels-first")
    assert runtime.chosen_by.endswith(f"no C++ compiler for torch.compile ({instruction_set()})")


def test_networks_without_a_graph_choice_and_other_devices_run_eagerly(compiler: None) -> None:
    for has_graph, device in ((False, "cpu"), (True, "cuda")):
        graph, layout, _ = fastest.chosen_settings("fp32", None, None, device, has_graph)
        assert (graph, layout) == ("eager", "channels-first")
    # a graph given to a planner without the choice: its network runs eagerly, so the layout is eager's
    assert fastest.chosen_settings("fp32", "compiled", None, "cpu", False)[:2] == ("compiled", "channels-first")


def test_a_flag_overrides_its_half_and_the_other_follows_it(compiler: None) -> None:
    assert choose_runtime("fp32", "eager", None, "cpu", True).layout == "channels-first"
    only_layout = choose_runtime("fp32", None, "channels-last", "cpu", True)
    assert (only_layout.graph, only_layout.layout) == ("compiled", "channels-last")
    assert only_layout.chosen_by.startswith("default rule: graph compiled;")
    both = choose_runtime("bf16", "eager", "time-major", "cpu", True)
    assert (both.graph, both.layout, both.chosen_by) == ("eager", "time-major", "flags")


def test_mixed_precision_gets_the_time_major_layout_it_needs() -> None:
    assert choose_runtime("mixed", None, None, "cpu", True).layout == "time-major"  # even eager, no compiler
    assert choose_runtime("mixed", "eager", None, "cpu", True).layout == "time-major"


def test_a_bad_or_retired_graph_flag_is_refused_before_the_rule_runs() -> None:
    with pytest.raises(ConfigError, match="`runtime.graph` frozen"):
        choose_runtime("fp32", "frozen", None, "cpu", True)
    with pytest.raises(ConfigError, match="unknown `runtime.graph` 'jit'"):
        choose_runtime("fp32", "jit", None, "cpu", True)
