"""The D4RL locomotion task end to end on real inputs: hopper data from the expert policy, start-conditioned
windows with their returns, tiny IMLE / Diffuser / value runs, and score-ranked MPC in gymnasium's Hopper-v4."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import TINY
from eval_helpers import assert_same_results
from typer.testing import CliRunner

from imlectl.artifacts import read_arrays, read_table
from imlectl.cli import app, main
from imlectl.config import resolve_preset
from imlectl.datasets.d4rl.schema import read_raw_artifact
from imlectl.datasets.loco import make_env, normalized_score, write_loco_dataset
from imlectl.datasets.windows import RETURN_DISCOUNT, load_windows, prepare_d4rl_windows
from imlectl.evaluation.locomotion import episode_seed
from imlectl.evaluation.results import read_evaluation
from imlectl.reports.locomotion import LOCOMOTION_PUBLISHED, dataset_level
from imlectl.training.run import train_model

VALUE = ["value.base_dim=8", "value.dim_mults=[1, 2]"]


@pytest.fixture(scope="module")
def hopper(project_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """3,000 steps of the TQC hopper, its windows, and tiny imle, diffuser and value runs on them."""
    root = tmp_path_factory.mktemp("hopper")
    raw = write_loco_dataset(root / "raw", "hopper", "expert", project_data / "policies", 3000, seed=0)
    windows = prepare_d4rl_windows(raw, root / "windows", horizon=32, stride=2)
    runs = {"raw": raw, "windows": windows}
    for name, family, preset, extra in (
        ("imle", "imle", "loco-hopper", []),
        ("diffuser", "diffusion", "diffuser-loco-hopper", ["diffusion.num_train_steps=5"]),
        ("value", "value", "diffuser-loco-hopper", ["diffusion.num_train_steps=5", "train.steps=60", *VALUE]),
    ):
        runs[name] = root / name
        train_model(windows, runs[name], resolve_preset(preset, [*TINY, *extra]), seed=0, family=family)
    return runs


def _eval(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, ["eval", *args])
    return result.exit_code, result.output


def test_locomotion_windows_are_conditioned_on_the_start_and_carry_discounted_returns(hopper: dict) -> None:
    windows = load_windows(hopper["windows"])
    assert windows.conditioning == "start" and windows.condition_dim == windows.observation_dim == 11
    arrays = read_raw_artifact(hopper["raw"])[1]
    rewards = arrays["rewards"].astype(np.float64)
    first_end = int(np.flatnonzero(arrays["terminals"] | arrays["timeouts"])[0])  # the first episode's last step
    assert windows.starts[4] + 32 <= first_end + 1  # the five windows checked lie in the first episode
    for i, start in enumerate(windows.starts[:5]):
        expected = sum(RETURN_DISCOUNT**k * rewards[start + k] for k in range(first_end + 1 - start))
        if arrays["terminals"][first_end]:  # Diffuser's termination penalty, -100 on the last reward of a fall
            expected -= 100 * RETURN_DISCOUNT ** (first_end - start)
        assert windows.returns[i] == pytest.approx(expected, rel=1e-5)


def test_value_training_fits_the_returns(hopper: dict) -> None:
    log = read_table(hopper["value"] / "train_log.parquet").to_pydict()
    assert log["step"][-1] == 60
    assert np.mean(log["loss"][-3:]) < 0.5 * np.mean(log["loss"][:3])


def test_eval_runs_score_ranked_mpc_in_hopper_and_is_reproducible(hopper: dict, tmp_path: Path) -> None:
    runs = ["--checkpoint", str(hopper["imle"]), "--value", str(hopper["value"])]
    common = ["--task", "hopper", "--planner", "imle", *runs, "--episodes", "2", "--max-steps", "15", "--seed", "3"]
    common += ["--candidates", "8"]
    for name in ("a", "b"):
        code, output = _eval(*common, "--out", str(tmp_path / name))
        assert code == 0, output
    first, second = read_evaluation(tmp_path / "a"), read_evaluation(tmp_path / "b")
    episodes = first.episodes.to_pydict()
    assert episodes == second.episodes.to_pydict()
    assert episodes["episode"] == [0, 1]
    for ret, score in zip(episodes["return"], episodes["score"], strict=True):
        assert score == pytest.approx(normalized_score("hopper", ret))
    steps = episodes["steps"]
    assert all(1 <= s <= 15 for s in steps) and first.latency.num_rows == sum(steps)
    assert first.summary.plans == sum(steps) and first.rollouts["candidates"].shape == (2, 8, 32, 14)
    observations, offsets = first.rollouts["observations"], first.rollouts["episode_offsets"]
    assert list(np.diff(offsets)) == [s + 1 for s in steps]
    for i in range(2):  # each episode starts from its seeded reset of the real env
        reset, _ = make_env("hopper").reset(seed=episode_seed(3, i))
        np.testing.assert_allclose(observations[offsets[i]], reset, rtol=1e-6)


def test_eval_on_two_workers_gives_the_episodes_of_one(hopper: dict, tmp_path: Path) -> None:
    runs = ["--checkpoint", str(hopper["imle"]), "--value", str(hopper["value"])]
    common = ["--task", "hopper", "--planner", "imle", *runs, "--episodes", "3", "--max-steps", "6", "--seed", "5"]
    for workers in (1, 2):
        code, output = _eval(
            *common, "--candidates", "4", "--workers", str(workers), "--out", str(tmp_path / str(workers))
        )
        assert code == 0, output
    assert_same_results(tmp_path / "1", tmp_path / "2")


def test_report_has_the_locomotion_score_table(hopper: dict, tmp_path: Path) -> None:
    runs = ["--checkpoint", str(hopper["imle"]), "--value", str(hopper["value"])]
    code, output = _eval("--task", "hopper", "--planner", "imle", *runs, "--episodes", "1", "--max-steps", "4",
                         "--candidates", "4", "--out", str(tmp_path / "e"))  # fmt: skip
    assert code == 0, output
    result = CliRunner().invoke(app, ["report", "--in", str(tmp_path / "e"), "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    report = (tmp_path / "r" / "report.md").read_text()
    assert "## D4RL locomotion scores" in report
    assert "| hopper | expert | imle | 20 | 1 |" in report  # no published score for expert data: dashes
    assert (tmp_path / "r" / "locomotion_episodes.png").stat().st_size > 0


def test_published_scores_are_found_by_dataset_level() -> None:
    assert dataset_level("hopper-medium-expert-v2") == "medium-expert"
    assert dataset_level("walker2d-medium-v2") == "medium"
    assert LOCOMOTION_PUBLISHED[(dataset_level("hopper-medium-v2"), "hopper")] == (74.3, 85.0)


def test_eval_runs_value_guided_diffuser(hopper: dict, tmp_path: Path) -> None:
    code, output = _eval("--task", "hopper", "--planner", "diffuser", "--checkpoint", str(hopper["diffuser"]),
                         "--value", str(hopper["value"]), "--episodes", "1", "--max-steps", "3", "--candidates",
                         "4", "--out", str(tmp_path / "d"))  # fmt: skip
    assert code == 0, output
    assert read_arrays(tmp_path / "d" / "rollouts.hdf5", ["plans"])["plans"].shape == (1, 32, 14)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--planner", "imle", "--value", "{value}", "--max-steps", "0"], "--max-steps must be > 0"),
        (["--planner", "imle"], "needs --value"),
        (["--planner", "imle", "--value", "{imle}"], "--value needs `train --model value`"),
        (["--planner", "diffuser", "--value", "{value}"], "needs a diffusion run"),
        (["--planner", "mppi", "--value", "{value}"], "unknown locomotion --planner 'mppi'"),
        (["--planner", "diffuser", "--value", "{value}", "--device", "cuda"], "runs on the CPU only"),
        (["--planner", "imle", "--value", "{value}", "--task", "walker2d"], "--task walker2d needs a walker2d"),
    ],
)
def test_bad_locomotion_eval_input_gives_one_line(
    hopper: dict, tmp_path: Path, capsys: pytest.CaptureFixture, args: list, message: str
) -> None:
    args = [a.format(value=hopper["value"], imle=hopper["imle"]) for a in args]
    task = [] if "--task" in args else ["--task", "hopper"]
    with pytest.raises(SystemExit) as exit_info:
        main(["eval", *task, "--checkpoint", str(hopper["imle"]), *args, "--out", str(tmp_path / "x")])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert exit_info.value.code == 2 and len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "x").exists()


def test_value_training_refuses_maze2d_windows(umaze_windows: Path, tmp_path: Path) -> None:
    with pytest.raises(Exception, match="`model` value trains on locomotion windows"):
        train_model(umaze_windows, tmp_path / "v", resolve_preset("loco-hopper", TINY), seed=0, family="value")
