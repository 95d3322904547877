"""The on-disk contract: artifact folders with a manifest, HDF5 tensors and Parquet tables."""

from imlectl.artifacts.atomic import atomic_directory, atomic_file, check_output, check_output_file, claim_output
from imlectl.artifacts.hdf5 import read_arrays, write_arrays
from imlectl.artifacts.manifest import (
    Manifest,
    file_sha256,
    input_record,
    read_manifest,
    write_manifest,
)
from imlectl.artifacts.tables import read_table, write_table

__all__ = [
    "Manifest",
    "atomic_directory",
    "atomic_file",
    "check_output",
    "check_output_file",
    "claim_output",
    "file_sha256",
    "input_record",
    "read_arrays",
    "read_manifest",
    "read_table",
    "write_arrays",
    "write_manifest",
    "write_table",
]
