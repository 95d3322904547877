"""The graph and layout a planner's network runs in when no flag says: the fastest measured for this machine.

`eval`, `bench` and `serve` leave `--graph` and `--layout` unset by default and ask `choose_runtime`. The rule
(docs/benchmarks.md, "Planning latency"): where torch.compile finds a C++ compiler, the compiled graph in the
time-major layout is the fastest setting at every batch measured (Maze2D K 1 to locomotion K 64, on AVX2 and
AMX CPUs alike), at 20-80 s of compilation per input signature on first use; without a compiler, the eager
network in the channels-first layout, the fastest torch-only setting (docs/benchmarks.md, "Without
TorchScript"). Networks on a GPU, and planners whose network has no graph choice (Diffuser, CFM, CoBL, the
ONNX planner), run eagerly and channels-first, as those planners always have. A flag given overrides its half
of the rule; the other half follows it (`--graph eager` alone runs channels-first, `--graph compiled` alone
time-major). dtype int8 runs the channels-first network's int8 graph on ONNX Runtime, the torch code around it
eagerly (imlectl/models/precision.py), so the rule gives it eager and channels-first. The runtime records which
settings the rule chose and why (`Runtime.chosen_by`).
"""

from __future__ import annotations

from typing import Final

from imlectl.cpu_features import instruction_set
from imlectl.models.frozen import check_graph, cpp_compiler
from imlectl.models.precision import INT8
from imlectl.models.runtime import FLAGS_CHOSE, Runtime

FAST_LAYOUT: Final = {"compiled": "time-major", "eager": "channels-first"}  # each graph's fastest layout


def fastest_graph(has_graph: bool, device: str, dtype: str = "fp32") -> tuple[str, str]:
    """(graph, why) of the rule: "compiled" on the CPU where a C++ compiler is found, else "eager"."""
    if dtype == INT8:
        return "eager", "the int8 network runs on ONNX Runtime"
    if not has_graph:
        return "eager", "this planner's network runs eagerly"
    if device != "cpu":
        return "eager", f"the network runs on {device}"
    compiler = cpp_compiler()
    if compiler is None:
        return "eager", f"no C++ compiler for torch.compile ({instruction_set()})"
    return "compiled", f"C++ compiler {compiler} ({instruction_set()})"


def chosen_settings(
    dtype: str, graph: str | None, layout: str | None, device: str, has_graph: bool
) -> tuple[str, str, str]:
    """(graph, layout, chosen_by) of the flags given (None: not given), the rest chosen by the rule.

    `has_graph`: whether the planner's network can run as a compiled graph (PlannerSpec.compiled_graph).
    dtype "mixed" needs the time-major layout, so the rule gives it that one whatever the graph; "int8" the
    channels-first one.
    """
    if graph is not None:
        check_graph(graph)
        if layout is not None:
            return graph, layout, FLAGS_CHOSE
    best, why = fastest_graph(has_graph, device, dtype)
    chosen = [f"graph {best}"] if graph is None else []
    graph = best if graph is None else graph
    if layout is None:  # a network without a graph choice runs eagerly, whatever the graph says
        fastest = FAST_LAYOUT[graph if has_graph else "eager"]
        layout = {"mixed": "time-major", INT8: "channels-first"}.get(dtype, fastest)
        chosen.append(f"layout {layout}")
    return graph, layout, f"default rule: {', '.join(chosen)}; {why}"


def choose_runtime(dtype: str, graph: str | None, layout: str | None, device: str, has_graph: bool) -> Runtime:
    """The Runtime of `chosen_settings`; ConfigError as Runtime's for settings that do not go together."""
    graph, layout, chosen_by = chosen_settings(dtype, graph, layout, device, has_graph)
    return Runtime(dtype, graph, layout, device, chosen_by)
