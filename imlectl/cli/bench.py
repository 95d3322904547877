"""`imlectl bench`: planning latency per planner / batch / dtype, or training steps/s of a preset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from imlectl.cli.console import console, progress_bar
from imlectl.cli.options import Overrides, Seed, Threads, configure_compute, slow_bf16_warnings
from imlectl.errors import ConfigError


def _split(value: str, cast: type = str) -> list:
    try:
        return [cast(item.strip()) for item in value.split(",") if item.strip()]
    except ValueError:
        raise ConfigError(f"could not parse {value!r} as a comma-separated list of {cast.__name__}") from None


def bench(
    out: Annotated[Path, typer.Option("--out", help="Benchmark artifact folder to write.")],
    task: Annotated[
        str, typer.Option("--task", help="Planning problem timed: maze2d, nav or loco (hopper, random weights).")
    ] = "maze2d",
    data: Annotated[
        Path | None,
        typer.Option("--data", help="nav: eth-ucy-windows (UCY scenes); --train: the windows to train on."),
    ] = None,
    planners: Annotated[str, typer.Option("--planners", help="Comma-separated planners.")] = "imle",
    batch: Annotated[
        str, typer.Option("--candidates", "--batch", help="Comma-separated K, candidates per plan.")
    ] = "1,8,64",
    dtype: Annotated[
        str,
        typer.Option(
            "--dtype", help="Comma-separated: fp32, bf16, mixed (time-major layout only); with --train also auto."
        ),
    ] = "fp32",
    graph: Annotated[
        str,
        typer.Option(
            "--graph", help="Comma-separated, for the IMLE planners: frozen (TorchScript), eager, compiled (inductor)."
        ),
    ] = "frozen",
    layout: Annotated[
        str,
        typer.Option(
            "--layout",
            help="Comma-separated network memory layouts: channels-first, channels-last, time-major"
            " (planning; --train: --set train.layout=...).",
        ),
    ] = "channels-first",
    device: Annotated[
        str, typer.Option("--device", help="Where the networks run: cpu, or cuda (imle and imle-mppi planners).")
    ] = "cpu",
    reference: Annotated[str | None, typer.Option("--reference", help="Planner the ratios refer to.")] = None,
    checkpoint: Annotated[
        Path | None, typer.Option("--checkpoint", help="Trained run (default: random weights).")
    ] = None,
    repeats: Annotated[int, typer.Option("--repeats", help="Timed plans per case.")] = 100,
    warmup: Annotated[int, typer.Option("--warmup", help="Untimed plans (or steps) per case first.")] = 10,
    burst: Annotated[
        int,
        typer.Option(
            "--burst",
            help="Plans of a case in a row per round, the last one timed: 1 times each plan right after the other "
            "cases' (caches cold), N > 1 as a robot running one planner sees it (caches warm).",
        ),
    ] = 1,
    train: Annotated[bool, typer.Option("--train", help="Time training steps of --preset instead.")] = False,
    preset: Annotated[str, typer.Option("--preset", help="Preset for --train.")] = "maze2d-umaze",
    model: Annotated[str, typer.Option("--model", help="Model family for --train.")] = "imle",
    steps: Annotated[int, typer.Option("--steps", help="Timed training steps for --train.")] = 50,
    overrides: Overrides = None,
    seed: Seed = 0,
    threads: Threads = 0,
) -> None:
    """Time planners in-process (warm-up, interleaved repetitions, median and p95), or training steps/s."""
    from imlectl.artifacts import check_output
    from imlectl.devices import device_description, resolve_device
    from imlectl.evaluation import bench as lib
    from imlectl.evaluation.bench_results import BENCH_KIND, write_bench
    from imlectl.training.bench import bench_training

    configure_compute(threads)
    check_output(out, BENCH_KIND, [path for path in (checkpoint, data) if path])
    dtypes = _split(dtype)
    if train:
        if device != "cpu":
            raise ConfigError("bench --train times training on the CPU; --device applies to planning benchmarks")
        if (layout, graph) != ("channels-first", "frozen"):
            raise ConfigError(
                "bench --train takes the layout and compilation as --set train.layout=... --set train.compile=true;"
                " --layout and --graph apply to planning benchmarks"
            )
        warnings = slow_bf16_warnings(*dtypes)
        with progress_bar(f"timing training of {preset}", (warmup + steps) * len(dtypes), warnings) as advance:
            summary = bench_training(
                preset, model, dtypes, steps=steps, warmup=warmup, seed=seed, overrides=overrides, data=data,
                progress=advance,
            )  # fmt: skip
        config = {"mode": "train", "preset": preset, "family": model, "warmup": warmup, "overrides": overrides or []}
        config["data"] = str(data) if data else "generated maze2d"
        write_bench(out, config, summary)
    else:
        names, sizes = _split(planners), _split(batch, int)
        cases = lib.bench_cases(names, sizes, dtypes, _split(graph), _split(layout))
        warnings = slow_bf16_warnings(*dtypes) if device == "cpu" else []
        with progress_bar(f"timing {len(cases)} case(s) on {task}", repeats, warnings) as advance:
            rows = lib.bench_planning(
                task,
                cases,
                checkpoint=checkpoint,
                repeats=repeats,
                warmup=warmup,
                seed=seed,
                data=data,
                progress=advance,
                device=device,
                burst=burst,
            )
        summary = lib.summarize_planning(rows, reference or names[0])
        lib.add_precision_errors(summary, task, checkpoint, seed, data)
        weights = f"checkpoint {checkpoint}" if checkpoint else "random weights"
        config = {
            "mode": "plan",
            "task": task,
            "repeats": repeats,
            "warmup": warmup,
            "burst": burst,
            "weights": weights,
        }
        config["device"] = device_description(resolve_device(device))
        write_bench(out, config, summary, rows, plot_title=f"{task} planning latency ({weights})")
    _print(summary, out)


def _print(summary: list[dict], out: Path) -> None:
    from imlectl.evaluation.bench_results import machine_description

    machine = machine_description()
    caption = (
        f"{machine['cpu']}, {machine['cores']} cores, {machine['isa']}, "
        f"{'' if machine['bf16_kernels'] else 'no '}bf16 kernels, {machine['threads']} threads"
    )
    table = Table(title=f"imlectl bench -> {out}", caption=caption)
    keys = [k for k in summary[0] if k not in ("generate_ms", "refine_ms", "select_ms", "preset", "family")]
    for key in keys:
        names = [row[key] for row in summary if isinstance(row[key], str)]  # kept whole on a narrow terminal
        table.add_column(key.replace("_", " "), justify="right", min_width=max(map(len, names), default=None))
    for row in summary:
        table.add_row(*(f"{row[k]:.4g}" if isinstance(row[k], float) else str(row[k]) for k in keys))
    console.print(table)


def register(app: typer.Typer) -> None:
    app.command("bench")(bench)
