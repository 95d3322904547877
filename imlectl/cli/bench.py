"""`imlectl bench`: planning latency per planner / batch / dtype, or training steps/s of a preset."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import FASTEST, Overrides, Seed, Threads, configure_compute, slow_bf16_warnings
from imlectl.errors import ConfigError


def _split(value: str, cast: type = str) -> list:
    try:
        return [cast(item.strip()) for item in value.split(",") if item.strip()]
    except ValueError:
        raise ConfigError(f"could not parse {value!r} as a comma-separated list of {cast.__name__}") from None


PLANNING = "Planning benchmarks"  # the help panels, one per mode
TRAINING = "Training benchmarks (--train)"
TASK_ALIASES = {"nav": "navigation"}  # `bench --task` names the command line also takes (docs/architecture.md)


def task_name(value: str | None) -> str | None:
    """The `bench --task` value with an alias replaced by the task's name (nav -> navigation)."""
    return TASK_ALIASES.get(value, value) if value is not None else None


@dataclass(frozen=True)
class PlanBench:
    """The options of a planning benchmark: planners x K x dtype x graph x layout cases, timed interleaved."""

    task: str = "maze2d"
    planners: str = "imle"
    candidates: str = "1,8,64"
    graph: str | None = None  # None: the default rule's (imlectl/models/fastest.py)
    layout: str | None = None
    device: str = "cpu"
    reference: str | None = None
    checkpoint: Path | None = None
    repeats: int = 100
    burst: int = 1


@dataclass(frozen=True)
class TrainBench:
    """The options of a training benchmark (`--train`): steps/s of a preset through the real training loop."""

    preset: str = "maze2d-umaze"
    model: str = "imle"
    steps: int = 50
    overrides: tuple[str, ...] = ()


BENCH_MODES = {"planning": PlanBench, "training": TrainBench}
TRAIN_HINTS = {  # what --train takes instead
    "layout": "the training layout is --set train.layout=...",
    "graph": "compiled training is --set train.compile=true",
    "device": "bench --train times training on the CPU",
}


def bench(
    out: Annotated[Path, typer.Option("--out", help="Benchmark artifact folder to write.")],
    task: Annotated[
        str | None,
        typer.Option(
            "--task",
            help="Planning problem timed: maze2d, navigation (alias nav) or loco (hopper, random weights).",
            show_default="maze2d",
            callback=task_name,
            rich_help_panel=PLANNING,
        ),
    ] = None,
    data: Annotated[
        Path | None,
        typer.Option(
            "--data",
            help="navigation: eth-ucy-windows (UCY scenes of its test split; --dtype int8 calibrates on its train "
            "split); maze2d --dtype int8: the --checkpoint's training windows to calibrate on; --train: the windows "
            "to train on.",
        ),
    ] = None,
    planners: Annotated[
        str | None,
        typer.Option("--planners", help="Comma-separated planners.", show_default="imle", rich_help_panel=PLANNING),
    ] = None,
    candidates: Annotated[
        str | None,
        typer.Option(
            "--candidates",
            "--batch",
            help="Comma-separated K, candidates per plan.",
            show_default="1,8,64",
            rich_help_panel=PLANNING,
        ),
    ] = None,
    dtype: Annotated[
        str | None,
        typer.Option(
            "--dtype",
            help="Comma-separated: fp32, bf16, mixed (time-major layout only), int8 (imle-onnx: the --checkpoint "
            "quantized in memory as `export onnx --quantize int8`, calibrated on 256 --data windows drawn with "
            "--seed; navigation imle, imle-mppi: the generator on ONNX Runtime's int8 graph, calibrated likewise; "
            "loco imle: its generator and value on ONNX Runtime's int8 graphs, calibrated on hopper "
            "states); with --train also auto (default there: fp32).",
            show_default=FASTEST,
        ),
    ] = None,
    graph: Annotated[
        str | None,
        typer.Option(
            "--graph",
            help="Comma-separated, for the IMLE planners: eager, compiled (inductor; needs a C++ compiler).",
            show_default=FASTEST,
            rich_help_panel=PLANNING,
        ),
    ] = None,
    layout: Annotated[
        str | None,
        typer.Option(
            "--layout",
            help="Comma-separated network memory layouts: channels-first, channels-last, time-major.",
            show_default=FASTEST,
            rich_help_panel=PLANNING,
        ),
    ] = None,
    device: Annotated[
        str | None,
        typer.Option(
            "--device",
            help="Where the networks run: cpu, or cuda (imle and imle-mppi planners).",
            show_default="cpu",
            rich_help_panel=PLANNING,
        ),
    ] = None,
    reference: Annotated[
        str | None,
        typer.Option("--reference", help="Planner the ratios refer to (default: the first).", rich_help_panel=PLANNING),
    ] = None,
    checkpoint: Annotated[
        Path | None,
        typer.Option("--checkpoint", help="Trained run (default: random weights).", rich_help_panel=PLANNING),
    ] = None,
    repeats: Annotated[
        int | None,
        typer.Option("--repeats", help="Timed plans per case.", show_default="100", rich_help_panel=PLANNING),
    ] = None,
    warmup: Annotated[int, typer.Option("--warmup", help="Untimed plans (or steps) per case first.")] = 10,
    burst: Annotated[
        int | None,
        typer.Option(
            "--burst",
            help="Plans of a case in a row per round, the last one timed: 1 times each plan right after the other "
            "cases' (caches cold), N > 1 as a robot running one planner sees it (caches warm).",
            show_default="1",
            rich_help_panel=PLANNING,
        ),
    ] = None,
    train: Annotated[
        bool, typer.Option("--train", help="Time training steps of --preset instead.", rich_help_panel=TRAINING)
    ] = False,
    preset: Annotated[
        str | None,
        typer.Option(
            "--preset",
            help="Preset to train, as `train --preset` names it for --model.",
            show_default="maze2d-umaze",
            rich_help_panel=TRAINING,
        ),
    ] = None,
    model: Annotated[
        str | None,
        typer.Option("--model", help="Model family to train.", show_default="imle", rich_help_panel=TRAINING),
    ] = None,
    steps: Annotated[
        int | None,
        typer.Option("--steps", help="Timed training steps.", show_default="50", rich_help_panel=TRAINING),
    ] = None,
    overrides: Overrides = None,
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Time planners in-process (warm-up, interleaved repetitions, median and p95), or training steps/s. Each mode
    takes its own options (grouped below); one of the other mode is refused."""
    from imlectl.artifacts import check_output
    from imlectl.evaluation.bench_results import BENCH_KIND, write_bench
    from imlectl.option_groups import given_options

    given = {
        "task": task, "planners": planners, "candidates": candidates, "graph": graph, "layout": layout,
        "device": device, "reference": reference, "checkpoint": checkpoint, "repeats": repeats, "burst": burst,
        "preset": preset, "model": model, "steps": steps, "overrides": tuple(overrides or ()),
    }  # fmt: skip
    mode = "training" if train else "planning"
    options = given_options(mode, BENCH_MODES, given, "bench --train" if train else "bench", TRAIN_HINTS)
    configure_compute(threads)
    check_output(out, BENCH_KIND, [path for path in (checkpoint, data) if path])
    if isinstance(options, TrainBench):
        dtypes = _split(dtype or "fp32")
        from imlectl.training.bench import bench_training

        warnings = slow_bf16_warnings(*dtypes)
        total = (warmup + options.steps) * len(dtypes)
        with progress_bar(f"timing training of {options.preset}", total, warnings) as advance:
            summary = bench_training(
                options.preset, options.model, dtypes, steps=options.steps, warmup=warmup, seed=seed,
                overrides=list(options.overrides), data=data, progress=advance,
            )  # fmt: skip
        config = {"mode": "train", "preset": options.preset, "family": options.model, "warmup": warmup}
        config |= {"overrides": list(options.overrides), "data": str(data) if data else "generated maze2d"}
        write_bench(out, config, summary)
    else:
        from imlectl.devices import device_description, resolve_device
        from imlectl.evaluation import bench as lib

        names = _split(options.planners)
        graphs, layouts = (_split(value) if value else None for value in (options.graph, options.layout))
        dtypes = _split(dtype) if dtype else [None]  # None: the default rule's for each planner
        batches = _split(options.candidates, int)
        from imlectl.models.fastest import network_has_attention

        attention = network_has_attention(options.checkpoint)
        cases = lib.bench_cases(names, batches, dtypes, graphs, layouts, options.device, options.task, attention)
        warnings = slow_bf16_warnings(*{case.dtype for case in cases}) if options.device == "cpu" else []
        with progress_bar(f"timing {len(cases)} case(s) on {options.task}", options.repeats, warnings) as advance:
            rows = lib.bench_planning(
                options.task, cases, checkpoint=options.checkpoint, repeats=options.repeats, warmup=warmup, seed=seed,
                data=data, progress=advance, device=options.device, burst=options.burst,
            )  # fmt: skip
        summary = lib.summarize_planning(rows, options.reference or names[0])
        lib.add_precision_errors(summary, options.task, options.checkpoint, seed, data)
        weights = f"checkpoint {options.checkpoint}" if options.checkpoint else "random weights"
        config = {"mode": "plan", "task": options.task, "repeats": options.repeats, "warmup": warmup}
        config |= {"burst": options.burst, "weights": weights}
        config["chosen_by"] = sorted({case.chosen_by for case in cases})  # who chose the graphs and layouts
        config["device"] = device_description(resolve_device(options.device))
        if any(case.dtype == "int8" for case in cases):  # bench_planning checked checkpoint and data
            config["quantization"] = lib.int8_record(options.task, options.checkpoint, data, seed)
        write_bench(out, config, summary, rows, plot_title=f"{options.task} planning latency ({weights})")
    _print(summary, out)


def _print(summary: list[dict], out: Path) -> None:
    from imlectl.evaluation.bench_results import machine_description

    machine = machine_description()
    caption = (
        f"{machine['cpu']}, {machine['cores']} cores, {machine['isa']}, "
        f"{'' if machine['bf16_kernels'] else 'no '}bf16 kernels, {machine['threads']} threads"
    )
    table = Table(title=f"imlectl bench -> {out}", caption=caption)
    hidden = ("generate_ms", "refine_ms", "select_ms", "preset", "family", "needs_checkpoint")
    keys = [k for k in summary[0] if k not in hidden]
    for key in keys:
        names = [row[key] for row in summary if isinstance(row[key], str)]  # kept whole on a narrow terminal
        table.add_column(key.replace("_", " "), justify="right", min_width=max(map(len, names), default=None))
    for row in summary:
        table.add_row(*(f"{row[k]:.4g}" if isinstance(row[k], float) else str(row[k]) for k in keys))
    console.print(table)


def register(app: typer.Typer) -> None:
    app.command("bench")(bench)
