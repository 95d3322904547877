"""`imlectl export ...`: trained models in deployable formats."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console
from imlectl.cli.options import Seed

app = typer.Typer(help="Export trained models (ONNX, AOTInductor) and evaluations (MCAP).", no_args_is_help=True)


@app.command("onnx")
def onnx(
    checkpoint: Annotated[Path, typer.Option("--checkpoint", help="Run folder from `imlectl train` (imle).")],
    out: Annotated[Path, typer.Option("--out", help="ONNX file to write (.onnx).")],
    candidates: Annotated[
        int | None,
        typer.Option("--candidates", help="Candidates per plan stored in the file (a navigation plan's are fixed)."),
    ] = None,
    opset: Annotated[
        int | None, typer.Option("--opset", help="ONNX opset (default 17; a navigation plan's is 18).")
    ] = None,
    planner: Annotated[
        str | None,
        typer.Option("--planner", help="A navigation run's plan to export whole: imle (default) or imle-mppi."),
    ] = None,
    quantize: Annotated[
        str | None, typer.Option("--quantize", help="int8: static QDQ quantization (default: float32).")
    ] = None,
    calibration: Annotated[
        Path | None, typer.Option("--calibration", help="--quantize: the run's training windows to calibrate on.")
    ] = None,
    calibration_windows: Annotated[
        int | None,
        typer.Option("--calibration-windows", help="--quantize: windows to calibrate on.", show_default="256"),
    ] = None,
    seed: Seed = 0,
) -> None:
    """Export the EMA generator to ONNX for the torch-free ONNX Runtime planner (needs the deploy extra); of a
    navigation run, its whole plan (generator, cost, MPPI) as one graph, with --candidates fixed."""
    from imlectl.export import export_onnx
    from imlectl.export.quantize import quantization_options

    quantization = quantization_options(quantize, calibration, calibration_windows, seed)
    path = export_onnx(
        checkpoint, out, num_candidates=candidates, opset=opset, planner=planner, quantization=quantization
    )
    console.print(f"[green]exported[/green] {checkpoint} -> {path} ({path.stat().st_size / 1e6:.2f} MB)")


@app.command("aoti")
def aoti(
    checkpoint: Annotated[Path, typer.Option("--checkpoint", help="Run folder from `imlectl train` (imle).")],
    out: Annotated[Path, typer.Option("--out", help="AOTInductor package to write (.pt2).")],
    candidates: Annotated[
        int | None,
        typer.Option("--candidates", help="K, the candidates per call the package runs.", show_default="the run's"),
    ] = None,
    layout: Annotated[
        str, typer.Option("--layout", help="Network memory layout: time-major, channels-first or channels-last.")
    ] = "time-major",
) -> None:
    """Compile the EMA generator into an AOTInductor package a C++ process loads without Python (needs a C++
    compiler; minutes on 2 cores)."""
    from imlectl.export.aoti import export_aoti

    path = export_aoti(checkpoint, out, num_candidates=candidates, layout=layout)
    console.print(f"[green]exported[/green] {checkpoint} -> {path} ({path.stat().st_size / 1e6:.2f} MB)")


@app.command("mcap")
def mcap(
    evaluation: Annotated[
        Path, typer.Option("--in", help="Navigation evaluation artifact (`imlectl eval --task ucy`).")
    ],
    out: Annotated[Path, typer.Option("--out", help="MCAP file to write (.mcap), for Foxglove.")],
) -> None:
    """Per scene: pedestrians, candidate plans, the chosen plan and the robot path, as Foxglove SceneUpdates."""
    from imlectl.reports.mcap_export import export_mcap

    path = export_mcap(evaluation, out)
    console.print(f"[green]exported[/green] {evaluation} -> {path} ({path.stat().st_size / 1e6:.2f} MB)")
