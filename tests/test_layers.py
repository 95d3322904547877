"""The layering of docs/architecture.md where it was broken once: planners import no export code (export registers
its planner), reports import no planner table (they read what the artifacts record)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
import torch

PACKAGE = Path(__file__).resolve().parent.parent / "imlectl"


def _imports(folder: Path) -> dict[str, set[str]]:
    """Every module each file of `folder` imports, at module level or inside a function."""
    found = {}
    for path in sorted(folder.rglob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
        found[str(path.relative_to(PACKAGE))] = names
    return found


@pytest.mark.parametrize(("layer", "above"), [("planners", "imlectl.export"), ("reports", "imlectl.planners")])
def test_a_layer_imports_nothing_of_the_one_named(layer: str, above: str) -> None:
    imports = _imports(PACKAGE / layer)
    assert imports  # the scan found the files
    assert {path: sorted(n for n in names if n.startswith(above)) for path, names in imports.items()} == {
        path: [] for path in imports
    }


def test_the_export_layer_registers_imle_onnx_for_a_process_that_imports_only_the_planners() -> None:
    script = (
        "import sys\n"
        "from imlectl.planners.registry import MAZE2D, NAVIGATION, planner_spec, planners_for\n"
        "assert 'imlectl.export.onnx' not in sys.modules\n"
        "spec = planner_spec('imle-onnx')\n"
        "from imlectl.export.onnx import ONNX_PLANNER, onnx_planner_from_model\n"
        "assert spec is ONNX_PLANNER and spec.factory is onnx_planner_from_model\n"
        "assert spec.onnx and spec.families == ('imle',) and spec.domains == (MAZE2D, NAVIGATION)\n"
        "print(','.join(planners_for(MAZE2D)))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=False, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["imle,diffuser,cfm,imle-onnx"]


def test_a_planner_name_is_registered_once() -> None:
    from imlectl.planners.registry import PlannerSpec, register_planner, registered_planners

    spec = registered_planners()["imle-onnx"]
    assert register_planner(spec) is spec  # the same spec again (a module imported twice): nothing changes
    with pytest.raises(ValueError, match="'imle' registered twice"):
        register_planner(PlannerSpec("imle", ("imle",), spec.factory, spec.domains))


def test_imle_onnx_from_a_run_exports_through_the_registered_factory(tiny_run: Path) -> None:
    from imlectl.errors import ConfigError
    from imlectl.planners.registry import build_planner

    try:
        import onnx  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("onnx is installed: tests/deploy/test_onnx.py runs the planner itself")
    with pytest.raises(ConfigError, match="onnx is not installed; install the deploy extra"):
        build_planner("imle-onnx", tiny_run, num_candidates=4)  # the in-memory export asks for onnx


def test_an_int8_network_reaches_the_export_layers_quantizer_by_name() -> None:
    from imlectl.errors import ConfigError
    from imlectl.planners.int8 import QUANTIZER_OWNER, int8_network

    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("onnxruntime is installed: tests/deploy/test_int8_locomotion.py runs the int8 networks")
    inputs = {"x": torch.zeros(4, 3)}
    with pytest.raises(ConfigError, match="int8 runs on ONNX Runtime: onnx or onnxruntime is not installed"):
        int8_network(torch.nn.Linear(3, 1), inputs, {"method": "MinMax"})
    assert QUANTIZER_OWNER in sys.modules  # imported by its name, as the planner registry imports its owners
