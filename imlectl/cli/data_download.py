"""`imlectl data download d4rl` and `imlectl data import d4rl`: D4RL HDF5 files -> raw artifacts."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console

download_app = typer.Typer(no_args_is_help=True)
import_app = typer.Typer(no_args_is_help=True)

OutOption = Annotated[Path, typer.Option("--out", help="Raw artifact folder to write.")]


@download_app.callback()
def _download() -> None:
    """Download a dataset and import it as a raw artifact."""


@import_app.callback()
def _import() -> None:
    """Import a local dataset file as a raw artifact."""


@download_app.command("d4rl")
def download_d4rl_command(
    name: Annotated[str, typer.Argument(help="D4RL dataset, e.g. maze2d-umaze-v1 or hopper-medium-v2.")],
    out: OutOption,
    url: Annotated[str | None, typer.Option("--url", help="Download from this URL (a mirror).")] = None,
    sha256: Annotated[str | None, typer.Option("--sha256", help="Expected SHA-256 of the file.")] = None,
    cache: Annotated[Path | None, typer.Option("--cache", help="Cache folder [OUT/../.downloads].")] = None,
) -> None:
    """Download an official D4RL file (resumable, checksummed) and import it as a raw artifact."""
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn, TransferSpeedColumn

    from imlectl.cli.console import error_console
    from imlectl.datasets.d4rl.download import download_d4rl

    columns = (TextColumn("[bold]{task.description}"), BarColumn(), DownloadColumn(), TransferSpeedColumn())
    with Progress(*columns, console=error_console) as progress:
        task = progress.add_task(name, total=None)
        path = download_d4rl(
            name,
            out,
            url=url,
            sha256=sha256,
            cache_dir=cache,
            progress=lambda n: progress.advance(task, n),
            on_total=lambda total: progress.update(task, total=total),
        )
    _print_summary(path)


@import_app.command("d4rl")
def import_d4rl_command(
    file: Annotated[Path, typer.Argument(help="A D4RL-format HDF5 file.")],
    out: OutOption,
    env: Annotated[str | None, typer.Option("--env", help="Dataset name [inferred from FILE].")] = None,
) -> None:
    """Validate a D4RL-format HDF5 file and import it as a raw artifact."""
    from imlectl.datasets.d4rl.importer import import_d4rl

    _print_summary(import_d4rl(file, out, env=env))


def _print_summary(path: Path) -> None:
    """One line: steps, observation and action dims, where the artifact is."""
    import h5py

    from imlectl.datasets.d4rl.schema import RAW_FILE

    with h5py.File(path / RAW_FILE, "r") as handle:
        steps, obs_dim = handle["observations"].shape
        act_dim = handle["actions"].shape[1]
    summary = f"{steps} steps, obs dim {obs_dim}, act dim {act_dim} -> {path}"
    console.print(summary, markup=False, soft_wrap=True)
