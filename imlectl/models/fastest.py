"""The graph, layout and dtype a planner's network runs in when no flag says: the fastest measured for this machine.

`eval`, `bench` and `serve` leave `--graph`, `--layout` and `--dtype` unset by default and ask `choose_runtime`.
The rule (docs/benchmarks.md, "Planning latency"): where torch.compile finds a C++ compiler, the compiled graph in the
time-major layout is the fastest setting at every batch measured (Maze2D K 1 to locomotion K 64, on AVX2 and
AMX CPUs alike), at 20-80 s of compilation per input signature on first use; without a compiler, the eager
network in the channels-first layout, the fastest torch-only setting (docs/benchmarks.md, "Without
TorchScript"). Networks on a GPU, and planners whose network has no graph choice (Diffuser, CFM, CoBL, the
ONNX planner), run eagerly and channels-first, as those planners always have. A network with attention blocks
(the halfcheetah presets') has no time-major path, so its compiled graph runs channels-last: the halfcheetah
plan, K 64, H 4, takes 22 ms there against 97 ms compiled channels-first and 118 ms eager (docs/benchmarks.md,
"D4RL halfcheetah-medium"). A flag given overrides its half
of the rule; the other half follows it (`--graph eager` alone runs channels-first, `--graph compiled` alone
time-major). The precision, where `--dtype` is not given, is float32 except on a CPU with bfloat16 kernels
(oneDNN's, on AMX) running the compiled graph, where it is what was measured fastest there for the problem
(`BF16_CPU_DTYPE`, docs/benchmarks.md "Planning latency" and "Mixed precision and the compiled cost"):
navigation `mixed` (IMLE-MPPI K 64 6.59 against 7.96 ms), locomotion `bf16` (the 512-channel levels' GEMMs),
Maze2D float32 (at K 1 neither pays). On a CPU without the kernels bf16 runs on reference loops, 10-90x
slower (docs/benchmarks.md, "A CPU without bfloat16 kernels"). int8 is never chosen (it needs calibration
windows and moves the output by 4-8 %); given, it runs the channels-first network's int8 graph on ONNX
Runtime and the torch code around it eagerly (imlectl/models/precision.py), so the rule gives it eager and
channels-first. The runtime records which settings the rule chose and why (`Runtime.chosen_by`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

from imlectl.cpu_features import has_bf16_kernels, instruction_set
from imlectl.errors import ConfigError
from imlectl.models.frozen import check_graph, cpp_compiler
from imlectl.models.precision import INT8
from imlectl.models.runtime import FLAGS_CHOSE, Runtime

FAST_LAYOUT: Final = {"compiled": "time-major", "eager": "channels-first"}  # each graph's fastest layout
ATTENTION_LAYOUT: Final = "channels-last"  # the compiled graph's fastest layout with attention (module docstring)
# problem -> the dtype measured fastest for its compiled network on a CPU with bfloat16 kernels (module docstring)
BF16_CPU_DTYPE: Final = {"maze2d": "fp32", "navigation": "mixed", "locomotion": "bf16"}
PROBLEMS: Final = tuple(BF16_CPU_DTYPE)  # what `problem` names: the planning problems of eval, bench and serve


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


def fastest_dtype(problem: str, graph: str, layout: str, device: str, has_graph: bool) -> tuple[str, str]:
    """(dtype, why) of the rule for a network run as `graph` / `layout` on `device` (module docstring)."""
    if problem not in BF16_CPU_DTYPE:
        raise ConfigError(f"unknown planning `problem` {problem!r}; known: {', '.join(PROBLEMS)}")
    if not has_graph or device != "cpu" or graph != "compiled":
        return "fp32", "float32 outside the compiled graph on the CPU"
    if not has_bf16_kernels():
        return "fp32", "no bfloat16 kernels"
    dtype = BF16_CPU_DTYPE[problem]
    if dtype == "mixed" and layout != "time-major":
        return "fp32", "mixed runs in the time-major layout only"
    return dtype, f"bfloat16 kernels, the fastest measured for {problem}"


def chosen_settings(
    dtype: str | None,
    graph: str | None,
    layout: str | None,
    device: str,
    has_graph: bool,
    problem: str,
    attention: bool = False,
) -> tuple[str, str, str, str]:
    """(dtype, graph, layout, chosen_by) of the flags given (None: not given), the rest chosen by the rule.

    `has_graph`: whether the planner's network can run as a compiled graph (PlannerSpec.compiled_graph);
    `problem`: one of PROBLEMS, whose measured-fastest dtype the rule picks; `attention`: whether the network has
    attention blocks (`network_has_attention`), which the time-major layout lacks. dtype "mixed" needs the
    time-major layout, so the rule gives it that one whatever the graph; "int8" the channels-first one.
    """
    if graph is not None:
        check_graph(graph)
    chosen: list[str] = []
    reasons: list[str] = []
    if graph is None or layout is None:
        best, why = fastest_graph(has_graph, device, dtype or "fp32")
        if graph is None:
            graph = best
            chosen.append(f"graph {best}")
        if layout is None:  # a network without a graph choice runs eagerly, whatever the graph says
            fastest = FAST_LAYOUT[graph if has_graph else "eager"]
            if attention and fastest == "time-major":
                fastest = ATTENTION_LAYOUT
                why += "; attention has no time-major path"
            layout = {"mixed": "time-major", INT8: "channels-first"}.get(dtype or "", fastest)
            chosen.append(f"layout {layout}")
        reasons.append(why)
    if dtype is None:
        dtype, why = fastest_dtype(problem, graph, layout, device, has_graph)
        chosen.append(f"dtype {dtype}")
        reasons.append(why)
    if not chosen:
        return dtype, graph, layout, FLAGS_CHOSE
    return dtype, graph, layout, f"default rule: {', '.join(chosen)}; {'; '.join(reasons)}"


def choose_runtime(
    dtype: str | None,
    graph: str | None,
    layout: str | None,
    device: str,
    has_graph: bool,
    problem: str,
    attention: bool = False,
) -> Runtime:
    """The Runtime of `chosen_settings`; ConfigError as Runtime's for settings that do not go together."""
    dtype, graph, layout, chosen_by = chosen_settings(dtype, graph, layout, device, has_graph, problem, attention)
    return Runtime(dtype, graph, layout, device, chosen_by)


def network_has_attention(*runs: Path | None) -> bool:
    """Whether any of the checkpoint directories `runs` (None or an ONNX file: skipped) holds a network with
    attention blocks (`model.attention`)."""
    from imlectl.models.checkpoint import read_checkpoint_info

    return any(run is not None and run.is_dir() and read_checkpoint_info(run).run.model.attention for run in runs)
