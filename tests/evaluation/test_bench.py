from pathlib import Path

import numpy as np
import pytest
import torch

from imlectl.artifacts import read_manifest, read_table
from imlectl.cli import main
from imlectl.cpu_features import instruction_set
from imlectl.errors import ConfigError
from imlectl.evaluation.bench import (
    BenchCase,
    bench_cases,
    bench_planning,
    precision_error,
    summarize_planning,
)
from imlectl.models import fastest


def test_planning_bench_interleaves_cases_and_ratios_refer_to_the_reference(tiny_run: Path) -> None:
    cases = [BenchCase("imle", 1, "fp32"), BenchCase("imle", 4, "fp32")]
    rows = bench_planning("maze2d", cases, checkpoint=tiny_run, repeats=3, warmup=1, seed=0)
    assert rows["batch"] == [1, 4, 1, 4, 1, 4]  # round-robin, so drift hits every case alike
    assert rows["repeat"] == [0, 0, 1, 1, 2, 2]
    assert all(t >= g for t, g in zip(rows["wall_ms"], rows["generate_ms"], strict=True))
    summary = summarize_planning(rows, "imle")
    assert [s["ratio_to_imle"] for s in summary] == [1.0, 1.0]
    assert summary[0]["median_ms"] == pytest.approx(np.median(rows["wall_ms"][0::2]))


def test_burst_plans_each_case_in_a_row_and_times_the_last(tiny_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from imlectl.planners.imle import IMLEPlanner

    calls: list[int] = []
    original = IMLEPlanner.plan
    monkeypatch.setattr(
        IMLEPlanner, "plan", lambda self, ctx, **kw: calls.append(self.num_candidates) or original(self, ctx, **kw)
    )
    cases = [BenchCase("imle", 1, "fp32"), BenchCase("imle", 2, "fp32")]
    rows = bench_planning("maze2d", cases, checkpoint=tiny_run, repeats=2, warmup=0, seed=0, burst=3)
    assert calls == [1, 1, 1, 2, 2, 2] * 2  # per round: three plans of each case in a row
    assert rows["batch"] == [1, 2, 1, 2]  # one timed plan per case and round
    with pytest.raises(ConfigError, match="`burst` must be > 0"):
        bench_planning("maze2d", cases, checkpoint=tiny_run, repeats=1, warmup=0, seed=0, burst=0)


def test_bench_cases_time_both_graphs_of_the_imle_planners_only() -> None:
    cases = bench_cases(["imle", "diffuser"], [1], ["fp32"], ["compiled", "eager"], ["channels-first"])
    assert [(c.planner, c.graph) for c in cases] == [("imle", "compiled"), ("imle", "eager"), ("diffuser", "eager")]
    rows = {
        "planner": ["imle", "imle", "diffuser"] * 2,
        "batch": [1] * 6,
        "dtype": ["fp32"] * 6,
        "graph": ["compiled", "eager", "eager"] * 2,
        "layout": ["channels-first"] * 6,
        "wall_ms": [2.0, 4.0, 100.0, 2.0, 4.0, 100.0],
    }
    rows |= {k: [0.0] * 6 for k in ("generate_ms", "refine_ms", "select_ms")}
    ratios = {(s["planner"], s["graph"]): s["ratio_to_imle"] for s in summarize_planning(rows, "imle")}
    # each IMLE graph against itself; a planner without graphs against the reference's first (default) one
    assert ratios == {("imle", "compiled"): 1.0, ("imle", "eager"): 1.0, ("diffuser", "eager"): 50.0}


def test_bench_cases_without_graph_or_layout_take_the_default_rule(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "cpp_compiler", lambda: "g++")
    cases = bench_cases(["imle", "diffuser", "mppi"], [1], ["fp32"])
    assert [(c.planner, c.graph, c.layout) for c in cases] == [
        ("imle", "compiled", "time-major"),  # the fastest measured where a C++ compiler is found
        ("diffuser", "eager", "channels-first"),  # no graph choice: as it always ran
        ("mppi", "eager", "channels-first"),
    ]
    assert all(c.chosen_by.startswith("default rule") for c in cases)
    given = bench_cases(["imle"], [1], ["fp32"], ["eager"])  # a graph given: the layout follows it
    assert [(c.graph, c.layout) for c in given] == [("eager", "channels-first")]
    assert given[0].chosen_by == "default rule: layout channels-first; C++ compiler g++ (" + instruction_set() + ")"
    flagged = bench_cases(["imle"], [1], ["fp32"], ["compiled"], ["channels-last"])
    assert [(c.graph, c.layout, c.chosen_by) for c in flagged] == [("compiled", "channels-last", "flags")]


def test_bench_cases_without_a_dtype_take_the_rules_per_problem(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "cpp_compiler", lambda: "g++")
    monkeypatch.setattr(fastest, "has_bf16_kernels", lambda: True)  # an AMX CPU: bf16 pays where measured
    navigation = bench_cases(["imle-mppi", "cfm"], [64], [None], task="navigation")
    assert [(c.planner, c.dtype, c.layout) for c in navigation] == [
        ("imle-mppi", "mixed", "time-major"),
        ("cfm", "fp32", "channels-first"),  # no compiled graph: float32, as it always ran
    ]
    assert [c.dtype for c in bench_cases(["imle"], [64], [None], task="loco")] == ["bf16"]
    assert [c.dtype for c in bench_cases(["imle"], [1], [None], task="maze2d")] == ["fp32"]
    monkeypatch.setattr(fastest, "has_bf16_kernels", lambda: False)
    assert [c.dtype for c in bench_cases(["imle"], [64], [None], task="loco")] == ["fp32"]


def test_bench_cases_time_layouts_of_networks_and_ratios_match_the_layout() -> None:
    cases = bench_cases(["imle", "mppi"], [8], ["fp32"], ["eager"], ["channels-first", "channels-last"])
    assert [(c.planner, c.layout) for c in cases] == [
        ("imle", "channels-first"),
        ("imle", "channels-last"),
        ("mppi", "channels-first"),  # no network: one layout
    ]
    rows = {
        "planner": ["imle", "imle", "mppi"],
        "batch": [8] * 3,
        "dtype": ["fp32"] * 3,
        "graph": ["eager", "eager", "eager"],
        "layout": ["channels-first", "channels-last", "channels-first"],
        "wall_ms": [4.0, 2.0, 8.0],
    }
    rows |= {k: [0.0] * 3 for k in ("generate_ms", "refine_ms", "select_ms")}
    ratios = {(s["planner"], s["layout"]): s["ratio_to_imle"] for s in summarize_planning(rows, "imle")}
    assert ratios == {("imle", "channels-first"): 1.0, ("imle", "channels-last"): 1.0, ("mppi", "channels-first"): 2.0}
    with pytest.raises(ConfigError, match="unknown layout 'nhwc'"):
        bench_cases(["imle"], [1], ["fp32"], ["eager"], ["nhwc"])


def test_int8_cases_run_eager_channels_first_and_their_ratio_refers_to_the_default_fp32(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(fastest, "cpp_compiler", lambda: "g++")
    cases = bench_cases(["imle", "diffuser"], [64], ["fp32", "int8"], task="loco")
    assert [(c.planner, c.dtype, c.graph, c.layout) for c in cases] == [
        ("imle", "fp32", "compiled", "time-major"),  # the default rule's
        ("imle", "int8", "eager", "channels-first"),  # the int8 networks' (ONNX Runtime, channels-first export)
        ("diffuser", "fp32", "eager", "channels-first"),  # no int8 networks: no int8 case
    ]
    assert cases[1].chosen_by.startswith("default rule: graph eager, layout channels-first; the int8 network")
    rows = {
        "planner": ["imle", "imle"] * 2,
        "batch": [64] * 4,
        "dtype": ["fp32", "int8"] * 2,
        "graph": ["compiled", "eager"] * 2,
        "layout": ["time-major", "channels-first"] * 2,
        "wall_ms": [150.0, 100.0, 160.0, 100.0],
    }
    rows |= {k: [0.0] * 4 for k in ("generate_ms", "refine_ms", "select_ms")}
    ratios = {s["dtype"]: s["ratio_to_fp32"] for s in summarize_planning(rows, "imle")}
    assert ratios == {"fp32": 1.0, "int8": pytest.approx(100 / 155)}
    with pytest.raises(ConfigError, match="int8 runs the int8 networks of `planners` imle on `task` loco; not of diff"):
        bench_cases(["diffuser"], [64], ["int8"], task="loco")
    with pytest.raises(ConfigError, match="`graph` eager and `layout` channels-first only"):
        bench_cases(["imle"], [64], ["int8"], ["compiled"], task="loco")


def test_navigation_int8_cases_are_the_imle_planners_generators(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastest, "cpp_compiler", lambda: "g++")
    cases = bench_cases(["imle-mppi", "imle", "mppi"], [8], ["fp32", "int8"], task="navigation")
    assert [(c.planner, c.dtype, c.graph, c.layout) for c in cases] == [
        ("imle-mppi", "fp32", "compiled", "time-major"),  # the default rule's
        ("imle-mppi", "int8", "eager", "channels-first"),  # the generator's int8 graph (ONNX Runtime)
        ("imle", "fp32", "compiled", "time-major"),
        ("imle", "int8", "eager", "channels-first"),
        ("mppi", "fp32", "eager", "channels-first"),  # no network: no int8 case
    ]
    with pytest.raises(ConfigError, match="int8 runs the int8 networks of `planners` imle, imle-mppi on `task` nav"):
        bench_cases(["cobl"], [8], ["int8"], task="navigation")


@pytest.mark.bf16
def test_bench_cli_writes_an_artifact_with_the_machine(tiny_run: Path, tmp_path: Path) -> None:
    args = ["bench", "--checkpoint", str(tiny_run), "--batch", "2", "--dtype", "fp32,bf16", "--repeats", "3"]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--warmup", "1", "--threads", "1", "--out", str(tmp_path / "b")])
    assert exit_info.value.code in (0, None)
    manifest = read_manifest(tmp_path / "b", "benchmark")
    machine = manifest.config["machine"]
    assert machine["threads"] == 1 and manifest.config["weights"].startswith("checkpoint")
    assert machine["isa"] == torch.backends.cpu.get_cpu_capability() and isinstance(machine["bf16_kernels"], bool)
    summary = read_table(tmp_path / "b" / "summary.parquet").to_pydict()
    assert summary["dtype"] == ["bf16", "fp32"]
    assert 0 < summary["rel_error_vs_fp32"][0] < 5e-2 and summary["rel_error_vs_fp32"][1] == 0.0
    assert (tmp_path / "b" / "latency.png").stat().st_size > 0


def test_bench_rejects_unknown_planner_and_task() -> None:
    with pytest.raises(ConfigError, match="known planners"):
        bench_planning("maze2d", [BenchCase("nope", 1, "fp32")], checkpoint=None, repeats=1, warmup=0, seed=0)
    with pytest.raises(ConfigError, match="unknown bench `task`"):
        bench_planning("cartpole", [BenchCase("imle", 1, "fp32")], checkpoint=None, repeats=1, warmup=0, seed=0)
    with pytest.raises(ConfigError, match="no locomotion planner 'mppi'"):
        bench_planning("loco", [BenchCase("mppi", 1, "fp32")], checkpoint=None, repeats=1, warmup=0, seed=0)


@pytest.mark.slow  # the full preset's network
def test_loco_bench_times_hopper_sized_planners_on_hopper_states(tiny_run: Path) -> None:
    from imlectl.evaluation.bench_loco import hopper_contexts

    contexts = hopper_contexts(3, seed=0)
    assert [c.observation.shape for c in contexts] == [(1, 11)] * 3
    assert not np.allclose(contexts[0].observation, contexts[1].observation)  # seeded resets, then random steps
    cases = [BenchCase("imle", 2, "fp32"), BenchCase("diffuser", 2, "fp32")]
    rows = bench_planning("loco", cases, checkpoint=None, repeats=2, warmup=1, seed=0)
    assert rows["planner"] == ["imle", "diffuser"] * 2
    assert all(r > 0 for p, r in zip(rows["planner"], rows["refine_ms"], strict=True) if p == "diffuser")
    with pytest.raises(ConfigError, match="random weights"):
        bench_planning("loco", cases[:1], checkpoint=tiny_run, repeats=1, warmup=0, seed=0)


def test_nav_bench_times_checkpoint_free_and_learned_planners(tmp_path_factory, project_data: Path) -> None:
    from nav_helpers import small_windows, tiny_nav_run

    windows, run = small_windows(tmp_path_factory, project_data), tiny_nav_run(tmp_path_factory, project_data)
    cases = [BenchCase(p, 4, "fp32") for p in ("straight", "mppi", "imle", "imle-mppi")]
    rows = bench_planning("navigation", cases, checkpoint=run, repeats=2, warmup=1, seed=0, data=windows)
    assert rows["planner"] == ["straight", "mppi", "imle", "imle-mppi"] * 2
    assert all(r > 0 for p, r in zip(rows["planner"], rows["refine_ms"], strict=True) if p == "imle-mppi")
    with pytest.raises(ConfigError, match="needs `checkpoint`"):
        bench_planning(
            "navigation", [BenchCase("imle", 4, "fp32")], checkpoint=None, repeats=1, warmup=0, seed=0, data=windows
        )


def test_nav_precision_error_is_measured_on_the_generated_controls(tmp_path_factory, project_data: Path) -> None:
    from nav_helpers import small_windows, tiny_nav_run

    windows, run = small_windows(tmp_path_factory, project_data), tiny_nav_run(tmp_path_factory, project_data)
    bf16 = precision_error("navigation", BenchCase("imle", 8, "bf16"), run, 0, windows)
    assert 1e-4 < bf16 < 0.2
    # the tiny network has no layer of WIDE_CHANNELS inputs: "mixed" multiplies it all in float32, exactly
    assert (
        precision_error("navigation", BenchCase("imle-mppi", 8, "mixed", "eager", "time-major"), run, 0, windows) == 0.0
    )


def test_bench_task_navigation_and_its_alias_nav(tmp_path_factory, project_data: Path, tmp_path: Path) -> None:
    """`bench --task navigation` is the name; the CLI takes `nav` for it (the library knows only the name)."""
    from nav_helpers import small_windows

    from imlectl.cli.bench import task_name

    assert [task_name(t) for t in ("nav", "navigation", "maze2d", "loco", None)] == [
        "navigation", "navigation", "maze2d", "loco", None,
    ]  # fmt: skip
    windows = small_windows(tmp_path_factory, project_data)
    for task in ("navigation", "nav"):
        args = ["bench", "--task", task, "--data", str(windows), "--planners", "straight", "--batch", "2"]
        with pytest.raises(SystemExit) as exit_info:
            main([*args, "--repeats", "2", "--warmup", "0", "--threads", "1", "--out", str(tmp_path / task)])
        assert exit_info.value.code in (0, None)
        assert read_manifest(tmp_path / task, "benchmark").config["task"] == "navigation"
    with pytest.raises(ConfigError, match="unknown bench `task` 'nav'; known: maze2d, navigation, loco"):
        bench_planning("nav", [BenchCase("straight", 2, "fp32")], checkpoint=None, repeats=1, warmup=0, seed=0)
