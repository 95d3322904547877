"""`imlectl data download d4rl|policies` and `imlectl data import d4rl`: D4RL HDF5 files -> raw artifacts,
RL Zoo model zips -> behaviour-policy .npz files."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imlectl.cli.console import console, progress_bar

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


@download_app.command("policies")
def download_policies_command(
    out: Annotated[Path, typer.Option("--out", help="Folder to write the .npz files into.")],
    names: Annotated[
        list[str] | None, typer.Argument(help="Catalogue policies, e.g. tqc_hopper sac_walker2d (default: all six).")
    ] = None,
    url: Annotated[
        str | None, typer.Option("--url", help="Convert this SB3 SAC/TQC model zip instead (another env or level).")
    ] = None,
    name: Annotated[str | None, typer.Option("--name", help="File name for --url's actor, e.g. sac_ant.npz.")] = None,
    sha256: Annotated[str | None, typer.Option("--sha256", help="Expected SHA-256 of --url's zip.")] = None,
) -> None:
    """Download RL Zoo actors (data/sources.toml, SHA-256-checked) and write them as policies .npz files."""
    from imlectl.datasets.loco.zoo import catalogue_policies, download_policies
    from imlectl.datasets.sources import SourceFile
    from imlectl.errors import ConfigError

    if url is None:
        if name is not None or sha256 is not None:
            raise ConfigError("--name and --sha256 go with --url")
        files = catalogue_policies(names or ())
    else:
        if names:
            raise ConfigError("give catalogue names or --url, not both")
        if name is None or not name.endswith(".npz"):
            raise ConfigError("--url needs --name <file>.npz")
        files = [SourceFile("policies", name, url, sha256, None, "unknown")]
    with progress_bar("policies", len(files)) as advance:
        paths = download_policies(files, out, progress=lambda _: advance(1))
    console.print(f"[green]converted[/green] {len(paths)} actor(s) -> {Path(out)}", soft_wrap=True)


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
