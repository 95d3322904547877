"""Sweep specs: parsing, templates, the expanded plan, the aggregation over seeds, and the refusals (no Ray needed)."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import pyarrow as pa
import pytest
import typer
from conftest import refused

from imlectl.cli import app
from imlectl.sweep.plan import plan_sweep
from imlectl.sweep.results import SweepResults
from imlectl.sweep.spec import load_spec
from imlectl.sweep.template import TemplateError, render

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "sweeps").glob("*.toml"))

GOOD = """
[vars]
steps = 10
sets = ["--set", "model.dim_mults=[1, 2]"]

[grid]
seed = [0, 1]
preset = [{ name = "a", model = "imle" }, { name = "b", model = "cfm" }]

[[setup]]
name = "data"
run = "data generate maze2d --maze umaze --seed 0 --out {out}"

[[setup]]
name = "per_seed"
over = ["seed"]
run = "data prepare d4rl --in {data} --horizon 32 --seed {seed} --out {out}"

[[stage]]
name = "train"
run = "train --model {model} --preset {preset} --data {per_seed} --steps {steps} --threads {cpus} {sets} --out {out}"

[[stage]]
name = "eval"
run = "imlectl eval --checkpoint {train} --seed {seed} --out {out}"
"""


def _spec(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


def test_templates_render_lists_as_arguments_and_refuse_unknown_names() -> None:
    context = {"sets": ["--set", "a=[1, 2]"], "p": Path("/x y/z"), "n": 3, "s": "--n {n}"}
    assert render("run {sets} --in {p} {s}", context) == ["run", "--set", "a=[1, 2]", "--in", "/x y/z", "--n", "3"]
    with pytest.raises(TemplateError, match="unknown name"):
        render("run {nope}", context)
    with pytest.raises(TemplateError, match="deep"):
        render("{a}", {"a": "{b}", "b": "{a}"})


def test_plan_expands_the_grid_setup_and_stages(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, GOOD))
    plan = plan_sweep(spec, tmp_path / "sw")
    sweep = (tmp_path / "sw").absolute()
    assert [[u.id for u in phase] for phase in plan.setup] == [
        ["setup data"],
        ["setup per_seed seed=0", "setup per_seed seed=1"],
    ]
    assert [job.id for job in plan.jobs] == ["seed=0,preset=a", "seed=0,preset=b", "seed=1,preset=a", "seed=1,preset=b"]
    train, evaluate = plan.jobs[3].stages
    assert train.args == (
        "train", "--model", "cfm", "--preset", "b", "--data", str(sweep / "setup/per_seed/seed=1"), "--steps", "10",
        "--threads", "1", "--set", "model.dim_mults=[1, 2]", "--out", str(sweep / "jobs/seed=1,preset=b/train"),
    )  # fmt: skip
    assert evaluate.args[:3] == ("eval", "--checkpoint", str(train.out))
    assert load_spec(_spec(tmp_path, GOOD), seeds=3).grid["seed"][-1].name == 2


@functools.cache
def _cli() -> object:
    return typer.main.get_command(app)


def _parse(args: tuple[str, ...]) -> None:
    """Parse `imlectl ARGS` as the CLI would, without running it: a renamed option raises."""
    command, rest = _cli(), list(args)
    while hasattr(command, "resolve_command"):  # a group: descend to the subcommand
        _, command, rest = command.resolve_command(command.make_context(command.name, [], resilient_parsing=True), rest)
    command.make_context(command.name, rest)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_specs_are_valid_imlectl_commands(path: Path, tmp_path: Path) -> None:
    plan = plan_sweep(load_spec(path), tmp_path / "sw")
    units = [unit for phase in plan.setup for unit in phase] + plan.jobs
    assert plan.jobs and len({stage.out for unit in units for stage in unit.stages}) == sum(
        len(u.stages) for u in units
    )
    for unit in units:
        for stage in unit.stages:
            _parse(stage.args)
    with pytest.raises(Exception, match="No such option"):
        _parse(("train", "--no-such-option", "1"))


def test_aggregate_is_mean_and_standard_error_over_seeds() -> None:
    from imlectl.reports.sweep import aggregate, sweep_table

    table = pa.table(
        {
            "job": ["s0", "s1", "s2", "t0"],
            "seed": [0, 1, 2, 0],
            "preset": ["a", "a", "a", "b"],
            "status": ["done", "done", "failed", "done"],
            "score_mean": [1.0, 3.0, None, 5.0],
        }
    )
    config = {"axes": ["seed", "preset"], "over": "seed", "metrics": ["score_mean"], "result_stage": "eval"}
    rows = aggregate(SweepResults(Path("sw"), config, table))
    assert rows[0] == {"preset": "a", "done": 2, "failed": 1, "score_mean": (2.0, 1.0, 2)}
    assert rows[1]["score_mean"] == (5.0, 0.0, 1)
    assert "| a | 2 | 1 | 2.000 ± 1.000 |" in sweep_table(SweepResults(Path("sw"), config, table))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[grid\n", "not valid TOML"),
        ('[grid]\nseed = [0]\n[[stage]]\nname = "t"\nrun = "train"\n', "--out {out}"),
        ('[grid]\nseed = [0]\n[[stage]]\nname = "t"\nrun = "train {x} --out {out}"\n', "unknown name {x}"),
        ('[grid]\nseed = [0]\n[[stage]]\nname = "seed"\nrun = "t --out {out}"\n', "the name 'seed' is taken"),
        ('[grid]\nseed = ["a/b"]\n[[stage]]\nname = "t"\nrun = "t --out {out}"\n', "may hold only"),
        ("[grid]\nseed = [0]\n[stages]\n", "unknown key(s) stages"),
        ('[grid]\nseed = [0]\n[resources]\ngpus = -1\n[[stage]]\nname = "t"\nrun = "t --out {out}"\n', "gpus"),
        ('[grid]\nx = [0]\n[[stage]]\nname = "t"\nrun = "t --out {out}"\n', "[report] over 'seed'"),
    ],
)
def test_a_bad_spec_is_one_line_naming_the_file(
    text: str, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = _spec(tmp_path, text)
    refused(capsys, expected, "sweep", str(path), "--out", str(tmp_path / "sw"))
    refused(capsys, str(path), "sweep", str(path), "--out", str(tmp_path / "sw"))
    assert not (tmp_path / "sw").exists()


def test_without_ray_one_line_says_how_to_install_it(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    refused(capsys, "pip install -e '.[cluster]'", "sweep", str(_spec(tmp_path, GOOD)), "--out", str(tmp_path / "sw"))
    assert not (tmp_path / "sw").exists()


def test_a_stage_is_done_only_with_its_artifact_kind_and_arguments(tmp_path: Path) -> None:
    from imlectl.artifacts import Manifest, write_manifest
    from imlectl.sweep.plan import StageRun
    from imlectl.sweep.stages import record_path, stage_done

    stage = StageRun("train", ("train", "--out", str(tmp_path / "train")), tmp_path / "train")
    stage.out.mkdir()
    (stage.out / "model.bin").write_bytes(b"weights")
    write_manifest(stage.out, Manifest("checkpoint", 1, "train", {}))
    assert not stage_done(stage)  # a valid artifact without a record: a run that was killed midway
    record_path(stage).write_text(json.dumps({"args": list(stage.args), "kind": "checkpoint"}))
    assert stage_done(stage)
    assert not stage_done(StageRun("train", (*stage.args, "--steps", "9"), stage.out))  # another command
    (stage.out / "model.bin").write_bytes(b"changed")
    assert not stage_done(stage)  # its files no longer match the manifest


def test_bad_options_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    spec, out = str(_spec(tmp_path, GOOD)), str(tmp_path / "sw")
    refused(capsys, "--imlectl", "sweep", spec, "--out", out, "--imlectl", str(tmp_path / "no-imlectl"))
    refused(capsys, "--cpus 2", "sweep", spec, "--out", out, "--cpus", "2", "--address", "auto")
    refused(capsys, "--seeds 0", "sweep", spec, "--out", out, "--seeds", "0")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "file").write_text("not an artifact")
    refused(capsys, "not an imlectl artifact", "sweep", spec, "--out", str(tmp_path / "other"))
