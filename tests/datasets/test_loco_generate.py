"""`imlectl data generate loco` on the real behaviour policies: the artifact, D4RL's bookkeeping, the
policies' behaviour, and one clear error line for each kind of bad input."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from imlectl.artifacts import file_sha256
from imlectl.cli import app, main
from imlectl.datasets.d4rl.schema import RAW_FILE, read_raw_artifact
from imlectl.datasets.loco import default_policies_dir, episode_returns, generate_loco, load_actor, normalized_score
from imlectl.datasets.loco import generate as generate_module
from imlectl.datasets.windows import prepare_d4rl_windows
from imlectl.errors import ConfigError

_STEPS = 3000  # seed 0: two falls (steps 897 and 1894) and one 1000-step timeout (step 2894)
_HOPPER_DT = 0.008  # Hopper-v4: timestep 0.002 x frame_skip 4


@pytest.fixture(scope="module")
def policies(project_data: Path) -> Path:
    return project_data / "policies"


def _generate(out: Path, *args: str) -> None:
    result = CliRunner().invoke(app, ["data", "generate", "loco", "--out", str(out), *args])
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def expert(project_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """hopper expert, through the CLI with --policies left to its default (the data folder's policies)."""
    out = tmp_path_factory.mktemp("loco") / "hopper-expert"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("IMLECTL_DATA", str(project_data))
        _generate(out, "--env", "hopper", "--steps", str(_STEPS), "--seed", "0")
    return out


@pytest.fixture(scope="module")
def data(expert: Path) -> dict[str, np.ndarray]:
    return read_raw_artifact(expert)[1]


def _episode_return(policy: Path, seed: int) -> float:
    """The deterministic policy's return over one Hopper-v4 episode from reset(seed)."""
    actor, env = load_actor(policy), generate_module.make_env("hopper")
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(actor.deterministic(obs))
        total, done = total + float(reward), terminated or truncated
    return total


def test_artifact_and_manifest(expert: Path, policies: Path, tmp_path: Path) -> None:
    manifest, _ = read_raw_artifact(expert)
    digest = file_sha256(policies / "tqc_hopper.npz")
    assert manifest.kind == "trajectories" and manifest.stage == "data generate loco"
    assert manifest.config == {
        "env": "hopper-expert-v2",
        "gym_env": "Hopper-v4",
        "policy": "tqc_hopper.npz",
        "policy_sha256": digest,
        "steps": _STEPS,
        "seed": 0,
        "source": "generated",
    }
    assert [item["sha256"] for item in manifest.inputs] == [digest]
    windows = prepare_d4rl_windows(expert, tmp_path / "windows", horizon=32, stride=8)
    assert (windows / "windows.hdf5").is_file()


def test_keys_shapes_dtypes(data: dict[str, np.ndarray]) -> None:
    dims = {"observations": 11, "next_observations": 11, "actions": 3, "infos/qpos": 6, "infos/qvel": 6}
    for key, dim in dims.items():
        assert data[key].shape == (_STEPS, dim) and data[key].dtype == np.float32, key
    for key, dtype in [("rewards", np.float32), ("infos/action_log_probs", np.float32), ("terminals", bool)]:
        assert data[key].shape == (_STEPS,) and data[key].dtype == dtype, key
    assert data["timeouts"].dtype == bool
    assert np.abs(data["actions"]).max() < 1.0


def test_states_rewards_and_transitions(data: dict[str, np.ndarray]) -> None:
    obs, nxt, qpos, qvel = data["observations"], data["next_observations"], data["infos/qpos"], data["infos/qvel"]
    # Hopper-v4's observation is qpos without x, then qvel clipped to [-10, 10]: infos/* is each row's state.
    assert np.array_equal(obs[:, :5], qpos[:, 1:]) and np.array_equal(obs[:, 5:], np.clip(qvel, -10, 10))
    ends = data["terminals"] | data["timeouts"]
    inside = np.flatnonzero(~ends[:-1])
    assert np.array_equal(nxt[inside], obs[inside + 1])
    # After an end the next row is a fresh reset: x back at 0 (+- reset noise 5e-3).
    assert np.abs(qpos[np.flatnonzero(ends[:-1]) + 1, 0]).max() < 0.01
    # reward = 1 (healthy) + forward velocity - 1e-3 |a|^2, with x from the next row's state.
    expected = (
        1.0 + (qpos[inside + 1, 0] - qpos[inside, 0]) / _HOPPER_DT - 1e-3 * np.sum(data["actions"][inside] ** 2, 1)
    )
    np.testing.assert_allclose(data["rewards"][inside], expected, atol=0.02)


def test_terminals_and_timeouts(data: dict[str, np.ndarray]) -> None:
    nxt, terminals, timeouts = data["next_observations"], data["terminals"], data["timeouts"]
    assert terminals.sum() == 2 and timeouts.sum() == 1 and not (terminals & timeouts).any()
    # Hopper terminates exactly when the next state is unhealthy (z <= 0.7 or |angle| >= 0.2).
    healthy = (nxt[:, 0] > 0.7) & (np.abs(nxt[:, 1]) < 0.2) & np.all(np.abs(nxt[:, 1:]) < 100, axis=1)
    assert np.array_equal(terminals, ~healthy)
    ends = np.flatnonzero(terminals | timeouts)
    lengths = np.diff(ends, prepend=-1)
    assert lengths[timeouts[ends]].tolist() == [1000] and lengths[terminals[ends]].max() < 1000


def test_log_probs_and_sampling(data: dict[str, np.ndarray], policies: Path) -> None:
    log_probs = data["infos/action_log_probs"]
    assert np.isfinite(log_probs).all()
    actor = load_actor(policies / "tqc_hopper.npz")
    mu, log_std = actor.gaussian(data["observations"])
    actions = torch.as_tensor(data["actions"], dtype=torch.float64)
    rows = (actions.abs() < 0.95).all(dim=1).numpy()  # atanh of a float32 action near +-1 is imprecise
    tanh_gaussian = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(torch.as_tensor(mu), torch.as_tensor(np.exp(log_std))),
        [torch.distributions.TanhTransform()],
    )
    expected = tanh_gaussian.log_prob(actions).sum(dim=1)
    np.testing.assert_allclose(log_probs[rows], expected.numpy()[rows], atol=1e-2)
    # The actions are stochastic samples: the implied standard-normal noise has mean 0 and std 1.
    eps = (np.arctanh(data["actions"].astype(np.float64)) - mu) / np.exp(log_std)
    eps = eps[rows]
    assert abs(eps.mean()) < 0.1 and abs(eps.std() - 1.0) < 0.1


def test_same_seed_same_bytes(policies: Path, tmp_path: Path) -> None:
    runs = {name: tmp_path / name for name in ("a", "b", "c")}
    for name, seed in [("a", "1"), ("b", "1"), ("c", "2")]:
        _generate(runs[name], "--env", "hopper", "--steps", "300", "--seed", seed, "--policies", str(policies))
    first, second, other = (read_raw_artifact(path)[1] for path in runs.values())
    assert file_sha256(runs["a"] / RAW_FILE) == file_sha256(runs["b"] / RAW_FILE)
    assert all(np.array_equal(first[key], second[key]) for key in first)
    assert not np.array_equal(first["actions"], other["actions"])


def test_medium_expert_is_the_medium_then_the_expert_dataset(policies: Path, tmp_path: Path) -> None:
    for name in ("medium", "expert", "medium-expert"):
        _generate(tmp_path / name, "--env", "hopper", "--policy", name, "--steps", "500", "--policies", str(policies))
    manifest, mixed = read_raw_artifact(tmp_path / "medium-expert")
    medium, expert = (read_raw_artifact(tmp_path / name)[1] for name in ("medium", "expert"))
    assert manifest.config["env"] == "hopper-medium-expert-v2" and len(mixed["observations"]) == 1000
    assert manifest.config["policy"] == "sac_hopper.npz+tqc_hopper.npz"
    for key in mixed:
        halves = [mixed[key][:500], mixed[key][500:]]
        if key == "timeouts":  # the medium half's unfinished last episode is ended, so no window spans both
            assert halves[0][-1] and not medium["timeouts"][-1] and not medium["terminals"][-1]
            halves[0] = halves[0][:-1]
            medium = medium | {key: medium[key][:-1]}
        assert np.array_equal(halves[0], medium[key]) and np.array_equal(halves[1], expert[key]), key


def test_expert_beats_medium(policies: Path) -> None:
    expert, medium = _episode_return(policies / "tqc_hopper.npz", 0), _episode_return(policies / "sac_hopper.npz", 0)
    # Measured (gymnasium 1.4, mujoco 4.1): TQC 3635 over the full 1000 steps, SAC 1100 (falls at step 298).
    assert expert > 3000 and medium < 1500


def test_summary_line(policies: Path, tmp_path: Path) -> None:
    args = ["data", "generate", "loco", "--env", "hopper", "--policy", "medium", "--steps", "700"]
    result = CliRunner().invoke(app, [*args, "--policies", str(policies), "--out", str(tmp_path / "m")])
    assert result.exit_code == 0, result.output
    line = result.stdout.strip()
    assert line.startswith("hopper-medium-v2: 700 steps, ") and "mean return" in line and "D4RL score" in line


def test_progress_and_scores(policies: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(generate_module, "PROGRESS_EVERY", 100)
    counts: list[int] = []
    generate_loco("hopper", load_actor(policies / "sac_hopper.npz"), 250, seed=0, progress=counts.append)
    assert counts == [100, 100, 50]
    assert normalized_score("hopper", -20.272305) == 0.0 and normalized_score("hopper", 3234.3) == 100.0
    assert normalized_score("walker2d", 4592.3) == pytest.approx(100.0)
    with pytest.raises(ConfigError, match="no D4RL reference returns for 'ant'"):
        normalized_score("ant", 0.0)
    ends = np.array([False, True, False, False, True, False])
    returns = episode_returns(np.arange(6, dtype=np.float32), ends, np.zeros(6, bool))
    assert returns.tolist() == [1.0, 9.0]


def test_make_env_is_quiet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = generate_module.make_env("halfcheetah")
    assert env.spec.id == "HalfCheetah-v4" and env.spec.max_episode_steps == 1000
    assert not [w for w in caught if "out of date" in str(w.message)]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_default_policies_dir(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("IMLECTL_DATA", raising=False)
    assert default_policies_dir() == Path(__file__).resolve().parents[2] / "data" / "policies"
    shutil.copyfile(default_policies_dir().parent / "sources.toml", tmp_path / "sources.toml")
    monkeypatch.setenv("IMLECTL_DATA", str(tmp_path))
    assert default_policies_dir() == tmp_path / "policies"


def _bad_policies(folder: Path, policies: Path) -> dict[str, Path]:
    """Policy files with one flaw each."""
    weights = dict(np.load(policies / "tqc_hopper.npz"))
    files = {"missing": folder / "missing.npz", "shape": folder / "shape.npz", "text": folder / "text.npz"}
    np.savez(files["missing"], **{k: v for k, v in weights.items() if k != "mu_bias"})
    np.savez(files["shape"], **(weights | {"latent_pi_2_bias": np.zeros(128, np.float32)}))
    files["text"].write_text("not a zip\n")
    return files


def test_bad_input(policies: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _bad_policies(tmp_path, policies)
    cases = [
        (["--env", "ant"], "unknown locomotion env 'ant'; known: halfcheetah, hopper, walker2d"),
        (["--env", "hopper", "--steps", "0"], "--steps must be > 0, got 0"),
        (["--env", "hopper", "--policy", "best"], "--policy must be expert, medium, medium-expert or a .npz file"),
        (["--env", "hopper", "--policy", str(policies / "tqc_walker2d.npz")], "dims 17/6, Hopper-v4 needs 11/3"),
        (["--env", "hopper", "--policy", str(tmp_path / "none.npz")], f"{tmp_path / 'none.npz'}: no such file"),
        (["--env", "hopper", "--policies", str(tmp_path)], f"{tmp_path / 'tqc_hopper.npz'}: no such file"),
        (["--env", "hopper", "--policy", str(bad["missing"])], f"{bad['missing']}: missing policy key(s) mu_bias"),
        (
            ["--env", "hopper", "--policy", str(bad["shape"])],
            "'latent_pi_2_weight' has shape (256, 256), expected (128",
        ),
        (["--env", "hopper", "--policy", str(bad["text"])], f"{bad['text']}: not a .npz file"),
    ]
    for args, message in cases:
        with pytest.raises(SystemExit) as exit_info:
            main(["data", "generate", "loco", "--policies", str(policies), *args, "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err.strip()
        assert exit_info.value.code == 2, args
        assert err.startswith("error:") and "\n" not in err and message in err, (args, err)
    assert not (tmp_path / "out").exists()
