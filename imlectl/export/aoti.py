"""Export a trained IMLE generator as an AOTInductor package (.pt2) that a C++ process runs without Python.

torch.export traces the EMA generator `f(z (K, latent_dim, H), cond (K, C)) -> (K, H, D)` (normalised, as the
ONNX export's graph) for one K, and AOTInductor compiles it, weights frozen in, into a shared library inside
the package: the generated C++ kernels of the compiled graph (imlectl/models/frozen.py), in the time-major
layout by default (its fastest, docs/benchmarks.md "Without TorchScript"). A robot process loads it with
libtorch's `torch::inductor::AOTIModelPackageLoader` (docs/deploy.md), Python with
`torch._inductor.aoti_load_package`. The package's metadata key "imlectl" holds the JSON of
`ExportedModelInfo` (imlectl/planners/onnx_runtime.py: shapes, K, the normaliser, the source checkpoint), so
the caller can build the inputs and unnormalise the output without imlectl. Building it needs a C++ compiler
and takes minutes on 2 cores; the package runs on CPUs with this machine's instruction set or a wider one.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Final

import torch

from imlectl.artifacts import atomic_file, input_record
from imlectl.errors import ConfigError
from imlectl.export.requirements import check_exportable, generator_facts
from imlectl.models.checkpoint import CheckpointInfo, read_checkpoint_info
from imlectl.models.frozen import COMPILE_OPTIONS, require_cpp_compiler
from imlectl.models.imle import IMLEGenerator
from imlectl.models.registry import load_model
from imlectl.models.unet import set_layout
from imlectl.planners.onnx_runtime import METADATA_KEY

PACKAGE_SUFFIX: Final = ".pt2"


def export_aoti(run_dir: Path, out: Path, *, num_candidates: int | None = None, layout: str = "time-major") -> Path:
    """Write the EMA generator of imle run `run_dir` to `out` (.pt2) for K `num_candidates` (default: the run's
    `plan.num_candidates`) in `layout`, atomically; returns `out`."""
    out = Path(out)
    if out.suffix != PACKAGE_SUFFIX:
        raise ConfigError(f"`out` must be a {PACKAGE_SUFFIX} file, got {out}")
    if read_checkpoint_info(run_dir).family != "imle":
        raise ConfigError(f"{run_dir}: not an imle checkpoint; AOTInductor export supports imle generators only")
    require_cpp_compiler("export aoti")
    model, info = load_model(run_dir)
    content = aoti_package_bytes(model, info, num_candidates, layout, source=input_record(run_dir))
    with atomic_file(out, PACKAGE_SUFFIX, [run_dir]) as tmp:
        tmp.write_bytes(content)
    return out


def aoti_package_bytes(
    model: IMLEGenerator,
    info: CheckpointInfo,
    num_candidates: int | None = None,
    layout: str = "time-major",
    *,
    source: dict[str, str] | None = None,
) -> bytes:
    """The AOTInductor package of a float32 IMLE generator for K `num_candidates`, with its imlectl metadata
    (`model` is left in `layout`)."""
    check_exportable(model, num_candidates)
    metadata = generator_facts(model, info, num_candidates, source)
    model = model.eval().requires_grad_(False)
    set_layout(model, layout)
    k = metadata.num_candidates
    inputs = (torch.zeros(k, model.latent_dim, model.horizon), torch.zeros(k, info.condition_dim))
    with torch.no_grad():
        program = torch.export.export(model, inputs)
        buffer = io.BytesIO()
        configs = {"freezing": COMPILE_OPTIONS["freezing"], "aot_inductor.metadata": {METADATA_KEY: metadata.to_json()}}
        torch._inductor.aoti_compile_and_package(program, package_path=buffer, inductor_configs=configs)
    return buffer.getvalue()
