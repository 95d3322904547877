"""`imlectl export aoti`: the AOTInductor package computes the eager generator's trajectories, loaded in Python
and in a C++ program built against the pip torch's libtorch (tests/deploy/aoti_generator.cpp, docs/deploy.md)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from imlectl.cli import app, main
from imlectl.models.frozen import cpp_compiler
from imlectl.models.registry import load_model
from imlectl.planners.onnx_runtime import METADATA_KEY, ExportedModelInfo, metadata_record

CANDIDATES = 4
needs_compiler = pytest.mark.skipif(cpp_compiler() is None, reason="AOTInductor needs a C++ compiler")
CPP_SOURCE = Path(__file__).with_name("aoti_generator.cpp")


@pytest.fixture(scope="module")
def package(tiny_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("aoti") / "generator.pt2"
    args = ["export", "aoti", "--checkpoint", str(tiny_run), "--out", str(out), "--candidates", str(CANDIDATES)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    return out


def _inputs(tiny_run: Path) -> tuple[torch.nn.Module, torch.Tensor, torch.Tensor]:
    model, info = load_model(tiny_run)  # the eager generator, channels-first
    generator = torch.Generator().manual_seed(0)
    z = torch.randn(CANDIDATES, model.latent_dim, model.horizon, generator=generator)
    return model, z, torch.rand(CANDIDATES, info.condition_dim, generator=generator) * 2 - 1


@pytest.mark.slow
@needs_compiler
def test_the_package_runs_the_eager_generator_in_python(package: Path, tiny_run: Path) -> None:
    loaded = torch._inductor.aoti_load_package(str(package))
    model, z, cond = _inputs(tiny_run)
    info = ExportedModelInfo.from_record(
        metadata_record(loaded.get_metadata()[METADATA_KEY], str(package)), str(package)
    )
    assert (info.num_candidates, info.horizon, info.latent_dim) == (CANDIDATES, model.horizon, model.latent_dim)
    with torch.inference_mode():
        torch.testing.assert_close(loaded(z, cond), model(z, cond), atol=1e-5, rtol=1e-4)


@pytest.mark.slow
@needs_compiler
def test_a_cpp_process_runs_the_package_without_python(package: Path, tiny_run: Path, tmp_path: Path) -> None:
    torch_dir = Path(torch.__file__).parent
    binary = tmp_path / "aoti_generator"
    abi = f"-D_GLIBCXX_USE_CXX11_ABI={int(torch._C._GLIBCXX_USE_CXX11_ABI)}"
    build = [cpp_compiler(), "-std=c++20", "-O1", abi, str(CPP_SOURCE), "-o", str(binary)]
    build += [f"-I{torch_dir / 'include'}", f"-L{torch_dir / 'lib'}", f"-Wl,-rpath,{torch_dir / 'lib'}"]
    subprocess.run([*build, "-ltorch", "-ltorch_cpu", "-lc10"], check=True, capture_output=True, timeout=600)
    model, z, cond = _inputs(tiny_run)
    z.numpy().tofile(tmp_path / "z.f32")
    cond.numpy().tofile(tmp_path / "cond.f32")
    shape = [str(n) for n in (CANDIDATES, model.latent_dim, model.horizon, cond.shape[1])]
    files = [str(tmp_path / name) for name in ("z.f32", "cond.f32", "out.f32")]
    run = subprocess.run([str(binary), str(package), *shape, *files], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert f'"num_candidates": {CANDIDATES}' in run.stdout  # the package's imlectl metadata
    with torch.inference_mode():
        expected = model(z, cond).numpy()
    np.testing.assert_allclose(np.fromfile(tmp_path / "out.f32", np.float32).reshape(expected.shape), expected,
                               atol=1e-5, rtol=1e-4)  # fmt: skip


def test_export_aoti_refuses_a_wrong_suffix_in_one_line(
    tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "aoti", "--checkpoint", str(tiny_run), "--out", str(tmp_path / "g.onnx")])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert exit_info.value.code == 2 and len(lines) == 1 and "--out must be a .pt2 file" in lines[0]
    assert not (tmp_path / "g.onnx").exists()
