"""The default rule: the fastest measured graph, layout and dtype where no flag says, and the record of who chose."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import tiny_config

from imlectl.cpu_features import instruction_set
from imlectl.errors import ConfigError
from imlectl.models import fastest
from imlectl.models.fastest import choose_runtime, network_has_attention


@pytest.fixture
def compiler(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "cpp_compiler", lambda: "/usr/bin/g++")


@pytest.fixture
def bf16_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "has_bf16_kernels", lambda: True)


@pytest.fixture
def no_bf16_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "has_bf16_kernels", lambda: False)


def test_with_a_compiler_the_rule_compiles_in_the_time_major_layout(compiler: None) -> None:
    runtime = choose_runtime("fp32", None, None, "cpu", True, "maze2d")
    assert (runtime.graph, runtime.layout) == ("compiled", "time-major")
    why = f"C++ compiler /usr/bin/g++ ({instruction_set()})"
    assert runtime.record()["chosen_by"] == f"default rule: graph compiled, layout time-major; {why}"


def test_without_a_compiler_the_rule_runs_the_network_eagerly_channels_first() -> None:
    runtime = choose_runtime("fp32", None, None, "cpu", True, "maze2d")  # tests/conftest.py: no compiler seen
    assert (runtime.graph, runtime.layout) == ("eager", "channels-first")
    assert runtime.chosen_by.endswith(f"no C++ compiler for torch.compile ({instruction_set()})")


def test_networks_without_a_graph_choice_and_other_devices_run_eagerly(compiler: None) -> None:
    for has_graph, device in ((False, "cpu"), (True, "cuda")):
        _, graph, layout, _ = fastest.chosen_settings("fp32", None, None, device, has_graph, "navigation")
        assert (graph, layout) == ("eager", "channels-first")
    # a graph given to a planner without the choice: its network runs eagerly, so the layout is eager's
    settings = fastest.chosen_settings("fp32", "compiled", None, "cpu", False, "maze2d")
    assert settings[1:3] == ("compiled", "channels-first")


def test_a_flag_overrides_its_half_and_the_other_follows_it(compiler: None) -> None:
    assert choose_runtime("fp32", "eager", None, "cpu", True, "maze2d").layout == "channels-first"
    only_layout = choose_runtime("fp32", None, "channels-last", "cpu", True, "maze2d")
    assert (only_layout.graph, only_layout.layout) == ("compiled", "channels-last")
    assert only_layout.chosen_by.startswith("default rule: graph compiled;")
    both = choose_runtime("bf16", "eager", "time-major", "cpu", True, "maze2d")
    assert (both.graph, both.layout, both.chosen_by) == ("eager", "time-major", "flags")


@pytest.mark.parametrize(("problem", "dtype"), [("navigation", "mixed"), ("locomotion", "bf16"), ("maze2d", "fp32")])
def test_with_bf16_kernels_the_compiled_network_runs_its_problems_fastest_dtype(
    compiler: None, bf16_kernels: None, problem: str, dtype: str
) -> None:
    runtime = choose_runtime(None, None, None, "cpu", True, problem)
    assert (runtime.dtype, runtime.graph, runtime.layout) == (dtype, "compiled", "time-major")
    assert runtime.chosen_by.startswith(f"default rule: graph compiled, layout time-major, dtype {dtype};")
    assert runtime.chosen_by.endswith(f"bfloat16 kernels, the fastest measured for {problem}")


def test_the_rule_keeps_float32_without_bf16_kernels_or_the_compiled_graph(
    compiler: None, no_bf16_kernels: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert choose_runtime(None, None, None, "cpu", True, "locomotion").dtype == "fp32"
    assert choose_runtime(None, None, None, "cpu", True, "navigation").chosen_by.endswith("no bfloat16 kernels")
    monkeypatch.setattr(fastest, "has_bf16_kernels", lambda: True)
    eager = choose_runtime(None, "eager", None, "cpu", True, "navigation")
    assert (eager.dtype, eager.chosen_by) == ("fp32", "default rule: layout channels-first, dtype fp32; "
        f"C++ compiler /usr/bin/g++ ({instruction_set()}); float32 outside the compiled graph on the CPU")  # fmt: skip
    # mixed needs time-major: another layout given keeps float32; a dtype given is the flag's
    assert choose_runtime(None, None, "channels-last", "cpu", True, "navigation").dtype == "fp32"
    assert choose_runtime("fp32", None, None, "cpu", True, "navigation").dtype == "fp32"
    assert choose_runtime(None, None, None, "cuda", True, "locomotion").dtype == "fp32"


def test_mixed_precision_gets_the_time_major_layout_it_needs() -> None:
    assert choose_runtime("mixed", None, None, "cpu", True, "navigation").layout == "time-major"  # even eager
    assert choose_runtime("mixed", "eager", None, "cpu", True, "navigation").layout == "time-major"


def test_a_bad_or_retired_graph_flag_or_an_unknown_problem_is_refused_before_the_rule_runs() -> None:
    with pytest.raises(ConfigError, match="`runtime.graph` frozen"):
        choose_runtime("fp32", "frozen", None, "cpu", True, "maze2d")
    with pytest.raises(ConfigError, match="unknown `runtime.graph` 'jit'"):
        choose_runtime("fp32", "jit", None, "cpu", True, "maze2d")
    with pytest.raises(ConfigError, match="unknown planning `problem` 'loco'"):
        choose_runtime(None, None, None, "cpu", True, "loco")


def test_a_network_with_attention_compiles_channels_last_since_time_major_has_no_attention_path(
    compiler: None,
) -> None:
    runtime = choose_runtime(None, None, None, "cpu", True, "locomotion", attention=True)
    assert (runtime.dtype, runtime.graph, runtime.layout) == ("fp32", "compiled", "channels-last")
    assert "attention has no time-major path" in runtime.chosen_by
    assert choose_runtime("fp32", "eager", None, "cpu", True, "locomotion", attention=True).layout == "channels-first"
    assert choose_runtime("fp32", None, None, "cpu", True, "locomotion").layout == "time-major"


def test_the_attention_probe_reads_each_checkpoints_model_config(
    umaze_windows: Path, tiny_run: Path, tmp_path: Path
) -> None:
    from imlectl.training.run import train_model

    with_attention = tmp_path / "attention-run"
    train_model(umaze_windows, with_attention, tiny_config("model.attention=true", "train.steps=2"), seed=0)
    assert not network_has_attention(None, tiny_run, tmp_path / "model.onnx")
    assert network_has_attention(tiny_run, with_attention)
