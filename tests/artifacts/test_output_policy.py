"""The output policy: `--out` is absent, empty, or an artifact of the kind the command writes; never an input,
inside one or around one, never a user's file or folder. A refusal is one red line, exit 2, nothing touched."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from nav_helpers import small_windows

from imlectl.artifacts import (
    Manifest,
    atomic_directory,
    atomic_file,
    file_sha256,
    read_manifest,
    write_arrays,
    write_manifest,
)
from imlectl.artifacts.atomic import MANIFEST_NAME
from imlectl.cli import main
from imlectl.errors import ArtifactError


def _run(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(list(args))
    return exit_info.value.code, capsys.readouterr().err


def _refused(capsys: pytest.CaptureFixture, expected: str, *args: str) -> None:
    code, err = _run(capsys, *args)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: ") and expected in lines[0], lines[0]


def _snapshot(root: Path) -> dict[str, str]:
    """Every path under `root` (hidden ones too) with the sha256 of each file: to show nothing was touched."""
    return {str(p.relative_to(root)): file_sha256(p) if p.is_file() else "dir" for p in sorted(root.rglob("*"))}


def _write(path: Path, kind: str = "test", inputs: tuple[Path, ...] = ()) -> None:
    with atomic_directory(path, kind, inputs) as tmp:
        write_arrays(tmp / "x.hdf5", {"x": np.arange(3)})
        write_manifest(tmp, Manifest(kind, 1, "test", {}))


@pytest.fixture(scope="module")
def evaluation(tiny_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-episode Maze2D evaluation of the tiny run."""
    from imlectl.evaluation.run import evaluate

    out = tmp_path_factory.mktemp("policy") / "ev"
    evaluate(task="maze2d-umaze", planner="imle", checkpoint=tiny_run, episodes=1, seed=0, out=out)
    return out


def test_report_refuses_a_user_folder(capsys, tiny_run: Path, tmp_path: Path) -> None:
    user = tmp_path / "d"
    (user / "b").mkdir(parents=True)
    (user / "keep.txt").write_text("x\n")
    before = _snapshot(tmp_path)
    _refused(capsys, "d: a folder that is not an imlectl artifact", "report", "--in", str(tiny_run), "--out", str(user))
    assert _snapshot(tmp_path) == before


def test_eval_refuses_its_checkpoint_as_out(capsys, tiny_run: Path, tmp_path: Path) -> None:
    run = shutil.copytree(tiny_run, tmp_path / "run")
    before = _snapshot(tmp_path)
    _refused(capsys, "run: is an input of this command", "eval", "--planner", "imle", "--task", "maze2d-umaze",
             "--checkpoint", str(run), "--episodes", "1", "--out", str(run))  # fmt: skip
    assert _snapshot(tmp_path) == before


def test_prepare_refuses_its_input(capsys, umaze_raw: Path, tmp_path: Path) -> None:
    raw = shutil.copytree(umaze_raw, tmp_path / "raw")
    before = _snapshot(tmp_path)
    _refused(capsys, "raw: is an input of this command",
             "data", "prepare", "d4rl", "--in", str(raw), "--horizon", "8", "--out", str(raw))  # fmt: skip
    assert _snapshot(tmp_path) == before


def test_report_refuses_its_input(capsys, evaluation: Path, tmp_path: Path) -> None:
    ev = shutil.copytree(evaluation, tmp_path / "ev")
    before = _snapshot(tmp_path)
    _refused(capsys, "ev: is an input of this command", "report", "--in", str(ev), "--out", str(ev))
    assert _snapshot(tmp_path) == before


def test_report_refuses_an_artifact_of_another_kind(capsys, evaluation: Path, tiny_run: Path, tmp_path: Path) -> None:
    ev = shutil.copytree(evaluation, tmp_path / "ev")
    before = _snapshot(tmp_path)
    _refused(capsys, "ev: holds a 'maze2d-evaluation' artifact, this command writes 'report'",
             "report", "--in", str(tiny_run), "--out", str(ev))  # fmt: skip
    assert _snapshot(tmp_path) == before


def test_eval_replaces_a_legacy_evaluation_of_its_task(evaluation: Path, tiny_run: Path, tmp_path: Path) -> None:
    from imlectl.evaluation.results import read_evaluation
    from imlectl.evaluation.run import evaluate

    ev = shutil.copytree(evaluation, tmp_path / "ev")
    record = json.loads((ev / MANIFEST_NAME).read_text())
    (ev / MANIFEST_NAME).write_text(json.dumps(record | {"kind": "evaluation"}))  # the legacy kind name
    assert read_evaluation(ev).summary == read_evaluation(evaluation).summary
    evaluate(task="maze2d-umaze", planner="imle", checkpoint=tiny_run, episodes=1, seed=0, out=ev)
    assert json.loads((ev / MANIFEST_NAME).read_text())["kind"] == "maze2d-evaluation"


def test_report_replaces_its_own_earlier_report(capsys, tiny_run: Path, tmp_path: Path) -> None:
    main_args = ["report", "--in", str(tiny_run), "--out", str(tmp_path / "r")]
    for _ in range(2):
        with pytest.raises(SystemExit) as exit_info:
            main(main_args)
        assert exit_info.value.code in (0, None)
    assert read_manifest(tmp_path / "r", "report").kind == "report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no lock, backup or temporary left


def test_export_mcap_refuses_a_file_inside_its_evaluation(
    capsys, tmp_path_factory: pytest.TempPathFactory, project_data: Path, tmp_path: Path
) -> None:
    from imlectl.evaluation.navigation import evaluate_navigation, write_navigation_evaluation
    from imlectl.planners.registry import build_planner

    windows = small_windows(tmp_path_factory, project_data)
    results = evaluate_navigation(build_planner("mppi", None, num_candidates=8), windows, scenes=1, radius=0.5, seed=0)
    ev = tmp_path / "eval"
    write_navigation_evaluation(ev, results)
    (tmp_path / "folder.mcap").mkdir()
    before = _snapshot(tmp_path)
    _refused(capsys, "rollouts.hdf5: is inside the input",
             "export", "mcap", "--in", str(ev), "--out", str(ev / "rollouts.hdf5"))  # fmt: skip
    _refused(capsys, "folder.mcap: exists and is not a .mcap file",
             "export", "mcap", "--in", str(ev), "--out", str(tmp_path / "folder.mcap"))  # fmt: skip
    assert _snapshot(tmp_path) == before
    read_manifest(ev, "navigation-evaluation")  # still whole: its sha256s verify


def test_an_input_inside_the_output_and_the_output_inside_an_input(tmp_path: Path) -> None:
    _write(tmp_path / "a")
    _write(tmp_path / "a" / "inner")
    with pytest.raises(ArtifactError, match="a: contains the input"):
        _write(tmp_path / "a", inputs=(tmp_path / "a" / "inner",))
    with pytest.raises(ArtifactError, match="new: is inside the input"):
        _write(tmp_path / "a" / "new", inputs=(tmp_path / "a",))
    assert not (tmp_path / "a" / "new").exists()


def test_files_dots_and_folders_under_files_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "file").write_text("mine\n")
    with pytest.raises(ArtifactError, match="file: exists and is not an artifact folder"):
        _write(tmp_path / "file")
    with pytest.raises(ArtifactError, match="is a file, not a folder"):
        _write(tmp_path / "file" / "out")
    monkeypatch.chdir(tmp_path)
    for name in (".", ".."):
        with pytest.raises(ArtifactError, match=f"`out` {name}: name the artifact to write"):
            _write(Path(name))
    with pytest.raises(ArtifactError, match="`out` must be a .mcap file"), atomic_file(tmp_path / "x.txt", ".mcap"):
        pass
    assert (tmp_path / "file").read_text() == "mine\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_an_unwritable_parent_is_refused(tmp_path: Path) -> None:
    locked = tmp_path / "ro"
    locked.mkdir(mode=0o555)
    try:
        with pytest.raises(ArtifactError, match="ro is not writable"):
            _write(locked / "out")
    finally:
        locked.chmod(0o755)


def test_an_empty_folder_or_an_artifact_of_the_same_kind_is_replaced(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    _write(tmp_path / "empty")
    _write(tmp_path / "empty")
    assert read_manifest(tmp_path / "empty", "test").kind == "test"
    with pytest.raises(ArtifactError, match="holds a 'test' artifact, this command writes 'windows'"):
        _write(tmp_path / "empty", kind="windows")


def test_bench_refuses_an_artifact_of_another_kind_before_timing(capsys, umaze_raw: Path, tmp_path: Path) -> None:
    raw = shutil.copytree(umaze_raw, tmp_path / "raw")
    before = _snapshot(tmp_path)
    _refused(capsys, "raw: holds a 'trajectories' artifact, this command writes 'benchmark'",
             "bench", "--out", str(raw), "--batch", "1", "--repeats", "2", "--warmup", "1")  # fmt: skip
    assert _snapshot(tmp_path) == before
