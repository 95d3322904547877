"""`imlectl data inspect PATH`: a rich summary of any artifact (manifest, files, shapes), then its kind's inspector."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from imlectl.cli.console import console


def inspect(path: Annotated[Path, typer.Argument(help="An artifact folder.")]) -> None:
    """Kind, manifest, files with shapes; then what the inspector of its kind in the artifact registry adds
    (windows, weights: statistics; the three evaluation kinds: the summary)."""
    from imlectl.artifacts import read_manifest
    from imlectl.artifacts.registry import artifact_kind
    from imlectl.cli.inspectors import mapping_table

    manifest = read_manifest(path)
    console.print(
        f"[bold]{path}[/bold]: kind [cyan]{manifest.kind}[/cyan], schema {manifest.schema_version}, "
        f"written by `imlectl {manifest.stage}` (imlectl {manifest.package_version})"
    )
    for record in manifest.inputs:
        console.print(f"  input {record['path']} (sha256 {record['sha256'][:12]}…)", markup=False)
    console.print(_files_table(path, manifest.files))
    console.print(mapping_table("config", {k: v for k, v in manifest.config.items() if k != "summary"}))
    kind = artifact_kind(manifest.kind)
    inspector = kind.load_inspector() if kind is not None else None
    if inspector is not None:
        inspector(path, manifest)


def _files_table(folder: Path, files: dict[str, str]) -> Table:
    from imlectl.artifacts import read_table

    table = Table("file", "size", "dataset / columns", "shape", "dtype", title="files")
    for name in sorted(files):
        file = folder / name
        size = f"{file.stat().st_size / 1e6:.2f} MB"
        if name.endswith((".hdf5", ".h5")):
            table.add_row(name, size, "", "", "")
            for key, shape, dtype in _hdf5_datasets(file):
                table.add_row("", "", key, shape, dtype)
        elif name.endswith(".parquet"):
            parquet = read_table(file)
            table.add_row(name, size, ", ".join(parquet.column_names), f"{parquet.num_rows:,} rows", "")
        else:
            table.add_row(name, size, "", "", "")
    return table


def _hdf5_datasets(file: Path) -> list[tuple[str, str, str]]:
    """(name, shape, dtype) of every dataset in an HDF5 file."""
    import h5py

    from imlectl.errors import ArtifactError

    rows: list[tuple[str, str, str]] = []

    def visit(key: str, obj: object) -> None:
        if isinstance(obj, h5py.Dataset):
            rows.append((key, str(obj.shape), str(obj.dtype)))

    try:
        with h5py.File(file, "r") as handle:
            handle.visititems(visit)
    except OSError as exc:
        raise ArtifactError(f"{file}: not a readable HDF5 file ({exc})") from None
    return rows
