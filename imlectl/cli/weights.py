"""`imlectl weights`: per-window loss weights from a windows artifact's returns (paper IV-B)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console
from imlectl.cli.options import Seed


def weights(
    windows: Annotated[Path, typer.Option("--in", help="Windows artifact (D4RL `windows` or `eth-ucy-windows`).")],
    out: Annotated[Path, typer.Option("--out", help="Weights artifact folder to write.")],
    scheme: Annotated[str, typer.Option("--scheme", help="exp, linear or none.")] = "exp",
    beta: Annotated[float, typer.Option("--beta", help="Temperature of the exponential weights.")] = 1.0,
    clip: Annotated[
        tuple[float, float] | None,
        typer.Option("--clip", help="Clip weights to [LO, HI] [exp: 0.1 3.0; others: none]."),
    ] = None,
    seed: Seed = 0,
) -> None:
    """Exponential exp((r - median) / (beta MAD)), linear (r - min) / (max - min), or uniform weights."""
    from imlectl.artifacts import read_manifest
    from imlectl.control.reward_weights import DEFAULT_EXP_CLIP, WeightConfig
    from imlectl.control.weights_artifact import write_weights

    bounds = clip if clip is not None else (DEFAULT_EXP_CLIP if scheme == "exp" else None)
    write_weights(windows, out, WeightConfig(scheme=scheme, beta=beta, clip=bounds), seed=seed)
    record = read_manifest(out).config
    stats = record["summary"]
    console.print(
        f"[green]weighted[/green] {record['num_windows']:,} windows by {record['return_column']} ({scheme}): "
        f"weights min {stats['min']:.3g}, median {stats['median']:.3g}, max {stats['max']:.3g} -> {out}",
        soft_wrap=True,
    )


def register(app: typer.Typer) -> None:
    app.command("weights")(weights)
