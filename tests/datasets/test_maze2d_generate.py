"""The D4RL waypoint controller and the Maze2D dataset generator."""

from __future__ import annotations

import numpy as np
import pytest

from imlectl.artifacts import file_sha256, read_manifest
from imlectl.datasets.d4rl.schema import RAW_FILE, read_raw_artifact
from imlectl.datasets.maze2d import WaypointController, generate_maze2d, grid_path, write_maze2d_dataset
from imlectl.datasets.maze2d.controller import grid_distances
from imlectl.envs.maze2d import MAZES, WALL, Maze2DEnv, free_cells, goal_cell, parse_layout
from imlectl.errors import ConfigError

_STEPS = 20_000
# D4RL gridcraft's Q-table action order: NOOP, UP, DOWN, LEFT, RIGHT as (d_row, d_col).
_D4RL_ACTIONS = ((0, 0), (0, -1), (0, 1), (-1, 0), (1, 0))


def _q_iteration_paths(grid: np.ndarray, target: tuple[int, int]) -> dict[tuple[int, int], list]:
    """D4RL's plan, written out: 50 sweeps of tabular Q-iteration (discount 0.99), then a greedy rollout
    from every cell (walls included) to `target`."""
    rows, cols = grid.shape
    moves = np.zeros((rows * cols, 5), dtype=np.int64)
    for r in range(rows):
        for c in range(cols):
            for a, (dr, dc) in enumerate(_D4RL_ACTIONS):
                nr, nc = r + dr, c + dc
                legal = 0 <= nr < rows and 0 <= nc < cols and (a == 0 or grid[nr, nc] != WALL)
                moves[r * cols + c, a] = nr * cols + nc if legal else r * cols + c
    goal = target[0] * cols + target[1]
    reward = np.zeros(rows * cols)
    reward[goal] = 1.0
    q = np.zeros((rows * cols, 5))
    for _ in range(50):
        q = reward[:, None] + 0.99 * q.max(axis=1)[moves]
    paths = {}
    for start in range(rows * cols):
        state, path = start, []
        for _ in range(100):
            state = moves[state, int(np.argmax(q[state]))]
            path.append((int(state // cols), int(state % cols)))
            if state == goal:
                break
        paths[(start // cols, start % cols)] = path
    return paths


@pytest.fixture(scope="module")
def umaze_data() -> dict[str, np.ndarray]:
    return generate_maze2d("umaze", _STEPS, seed=3)


@pytest.mark.parametrize("maze", sorted(MAZES))
def test_bfs_path_equals_q_iteration(maze: str) -> None:
    grid = parse_layout(maze)
    for target in free_cells(grid):
        distances = grid_distances(grid, target)
        for start, expected in _q_iteration_paths(grid, target).items():
            assert grid_path(grid, start, target, distances) == expected, (start, target)


def test_waypoints_jittered_except_target() -> None:
    controller = WaypointController("umaze", np.random.default_rng(0))
    controller.get_action(np.array([2.8, 0.8]), np.zeros(2), np.array([1.0, 1.0]))
    cells = [(3, 2), (3, 3), (2, 3), (1, 3), (1, 2), (1, 1)]
    jitter = np.asarray(cells, dtype=np.float64) - controller.waypoints
    assert np.all((jitter[:-1] >= 0.0) & (jitter[:-1] < 0.2)) and np.all(jitter[-1] == 0.0)


@pytest.mark.parametrize("maze", sorted(MAZES))
def test_controller_reaches_goal_from_every_cell(maze: str) -> None:
    env = Maze2DEnv(maze)
    goal = np.asarray(goal_cell(env.grid), dtype=np.float64)
    for cell in free_cells(env.grid):
        controller = WaypointController(maze, np.random.default_rng(0))
        env.set_state(np.asarray(cell, dtype=np.float64) - 0.2, np.zeros(2))
        obs = env.observation()
        for _ in range(env.max_episode_steps):
            action, solved = controller.get_action(obs[:2], obs[2:], env.target)
            if solved:
                break
            obs, _ = env.step(action)
        assert solved, f"{maze}: not solved from {cell}"
        assert np.linalg.norm(obs[:2] - goal) < 0.1


def test_same_seed_same_arrays(umaze_data: dict[str, np.ndarray]) -> None:
    again = generate_maze2d("umaze", _STEPS, seed=3)
    other = generate_maze2d("umaze", _STEPS, seed=4)
    assert umaze_data.keys() == again.keys()
    for key in umaze_data:
        assert np.array_equal(umaze_data[key], again[key]), key
    assert not np.array_equal(umaze_data["observations"], other["observations"])


def test_keys_dtypes_and_values(umaze_data: dict[str, np.ndarray]) -> None:
    shapes = {
        "observations": (4, np.float32),
        "actions": (2, np.float32),
        "infos/goal": (2, np.float32),
        "infos/qpos": (2, np.float32),
        "infos/qvel": (2, np.float32),
    }
    for key, (dim, dtype) in shapes.items():
        assert umaze_data[key].shape == (_STEPS, dim) and umaze_data[key].dtype == dtype, key
    assert umaze_data["rewards"].dtype == np.float32 and umaze_data["rewards"].shape == (_STEPS,)
    assert set(np.unique(umaze_data["rewards"])) == {0.0, 1.0}
    assert umaze_data["terminals"].dtype == bool and not umaze_data["terminals"].any()
    assert umaze_data["timeouts"].dtype == bool and umaze_data["timeouts"].sum() > 10
    assert np.abs(umaze_data["actions"]).max() <= 1.0


def test_d4rl_bookkeeping(umaze_data: dict[str, np.ndarray]) -> None:
    obs, qpos, goal = umaze_data["observations"], umaze_data["infos/qpos"], umaze_data["infos/goal"]
    done = np.flatnonzero(umaze_data["timeouts"][:-1])
    # D4RL keeps the stale observation after a done step, while infos/qpos moves on.
    assert np.array_equal(obs[done + 1], obs[done])
    assert not np.array_equal(qpos[done + 1], obs[done + 1, :2])
    fresh = np.setdiff1d(np.arange(_STEPS), done + 1)
    assert np.array_equal(obs[fresh, :2], qpos[fresh])
    # A new target after each done step, the same target otherwise.
    changed = np.flatnonzero(np.any(goal[1:] != goal[:-1], axis=1))
    assert set(changed) <= set(done)
    # Sparse relabel: within 0.5 of the maze's G cell (1, 1).
    near = np.linalg.norm(obs[:, :2] - np.array([1.0, 1.0], dtype=np.float32), axis=1) <= 0.5
    assert np.array_equal(umaze_data["rewards"] == 1.0, near)


def test_progress_counts() -> None:
    counts: list[int] = []
    generate_maze2d("umaze", 25_000, seed=0, progress=counts.append)
    assert counts == [10_000, 10_000, 5_000]


@pytest.mark.parametrize("steps", [0, -5])
def test_bad_steps(steps: int) -> None:
    with pytest.raises(ConfigError, match=f"`steps` must be > 0, got {steps}"):
        generate_maze2d("umaze", steps, seed=0)


def test_written_artifact_is_reproducible(tmp_path) -> None:
    first = write_maze2d_dataset(tmp_path / "a", "umaze", 5_000, seed=7)
    second = write_maze2d_dataset(tmp_path / "b", "umaze", 5_000, seed=7)
    assert file_sha256(first / RAW_FILE) == file_sha256(second / RAW_FILE)
    manifest, arrays = read_raw_artifact(first)
    assert manifest.config == {
        "env": "maze2d-umaze-v1",
        "maze": "umaze",
        "steps": 5_000,
        "seed": 7,
        "source": "generated",
    }
    assert manifest.stage == "data generate maze2d"
    assert sorted(arrays) == sorted(generate_maze2d("umaze", 10, seed=0))
    assert read_manifest(second).files == manifest.files


def test_cli_command(tmp_path) -> None:
    data_generate = pytest.importorskip("imlectl.cli.data_generate")
    from typer.testing import CliRunner

    out = tmp_path / "umaze"
    result = CliRunner().invoke(data_generate.app, ["maze2d", "--steps", "3000", "--seed", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "3,000 steps" in result.output
    assert (out / RAW_FILE).is_file()
