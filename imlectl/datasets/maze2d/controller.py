"""D4RL's Maze2D waypoint controller: a grid path to the target, tracked by a PD law.

Follows D4RL (Farama-Foundation/D4RL) `d4rl/pointmaze/waypoint_controller.py` (WaypointController) with
the grid path of `d4rl/pointmaze/q_iteration.py` over `d4rl/pointmaze/gridcraft/grid_env.py`.

Deviations from D4RL:
- The path comes from a breadth-first search from the target instead of 50 sweeps of tabular Q-iteration
  (discount 0.99). The rollout is the same: D4RL's Q-values of cells at equal distance from the target are
  bit-identical, so its argmax picks the first action (order NOOP, UP, DOWN, LEFT, RIGHT) that reaches a
  cell closest to the target. Like 50 sweeps, a cell more than 49 moves away sees all-zero values and
  stays put (NOOP); no cell of the three mazes is that far.
- Waypoint jitter comes from the Generator passed in, not numpy's global RNG.
- D4RL fails (IndexError) if the ball reaches the last waypoint of a path that stops short of the target;
  here the waypoint index stops at the last waypoint.
- The initial target is "none" (forcing a plan on the first call) rather than D4RL's accidental (0, 0).

Kept from D4RL on purpose: the "velocity" tested against vel_thresh is the displacement since the previous
call (`_waypoint_prev_loc - location`), not the `velocity` argument, which only enters the D term; after a
re-plan the previous location is the gridified start cell.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from imlectl.envs.maze2d.layouts import WALL, parse_layout

# D4RL gridcraft action order: NOOP, UP, DOWN, LEFT, RIGHT as (d_row, d_col).
ACTIONS: tuple[tuple[int, int], ...] = ((0, 0), (0, -1), (0, 1), (-1, 0), (1, 0))
MAX_WAYPOINTS = 100  # D4RL max_ts of the grid rollout
Q_ITERATIONS = 50  # D4RL num_itrs: cells farther than Q_ITERATIONS - 1 moves see no value
_JITTER = 0.2  # intermediate waypoints are the cell minus U(0, 1) * 0.2 per coordinate
_UNREACHED = 1 << 30


def gridify(point: np.ndarray) -> tuple[int, int]:
    """D4RL gridify_state: round each coordinate to the nearest int (Python round: half to even)."""
    return int(round(float(point[0]))), int(round(float(point[1])))


def grid_distances(grid: np.ndarray, target: tuple[int, int]) -> np.ndarray:
    """Moves from every cell to `target` with 4-neighbour steps into non-wall cells (BFS, int64 grid).

    Wall cells get a distance too (one more than their best non-wall neighbour), since a ball near a wall
    can be gridified onto one; unreachable cells get a large sentinel.
    """
    rows, cols = grid.shape
    dist = np.full(grid.shape, _UNREACHED, dtype=np.int64)
    dist[target] = 0
    queue = deque([target])
    while queue:
        r, c = queue.popleft()
        for dr, dc in ACTIONS[1:]:
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and grid[nr, nc] != WALL and dist[nr, nc] == _UNREACHED:
                dist[nr, nc] = dist[r, c] + 1
                queue.append((nr, nc))
    for r, c in np.argwhere(grid == WALL):
        near = [dist[r + dr, c + dc] for dr, dc in ACTIONS[1:] if _legal(grid, r + dr, c + dc)]
        if near and min(near) < _UNREACHED:
            dist[r, c] = min(near) + 1
    return dist


def _legal(grid: np.ndarray, r: int, c: int) -> bool:
    return 0 <= r < grid.shape[0] and 0 <= c < grid.shape[1] and grid[r, c] != WALL


def grid_path(
    grid: np.ndarray, start: tuple[int, int], target: tuple[int, int], distances: np.ndarray | None = None
) -> list[tuple[int, int]]:
    """The cells D4RL's greedy Q-value rollout visits from `start` (excluded) to `target`, at most 100.

    `distances` is `grid_distances(grid, target)`, computed when not given.
    """
    dist = grid_distances(grid, target) if distances is None else distances
    value = np.where(dist <= Q_ITERATIONS - 1, dist, _UNREACHED)  # lower is better; _UNREACHED = all-zero Q
    cell, path = start, []
    for _ in range(MAX_WAYPOINTS):
        best, best_value = cell, value[cell]  # NOOP first: ties go to the lowest action index
        for dr, dc in ACTIONS[1:]:
            nxt = (cell[0] + dr, cell[1] + dc)
            if _legal(grid, *nxt) and value[nxt] < best_value:
                best, best_value = nxt, value[nxt]
        cell = best
        path.append(cell)
        if cell == target:
            break
    return path


class WaypointController:
    """D4RL's WaypointController: `get_action(location, velocity, target) -> (action (2,), solved)`."""

    def __init__(
        self,
        maze: str,
        rng: np.random.Generator,
        *,
        p_gain: float = 10.0,
        d_gain: float = -1.0,
        solve_thresh: float = 0.1,
        vel_thresh: float = 0.1,
    ) -> None:
        self._grid = parse_layout(maze)
        self._rng = rng
        self.p_gain = p_gain
        self.d_gain = d_gain
        self.solve_thresh = solve_thresh
        self.vel_thresh = vel_thresh
        self._target: tuple[int, int] | None = None
        self._distances: dict[tuple[int, int], np.ndarray] = {}  # grid_distances per target cell
        self._waypoints: list[tuple[float, float]] = []
        self._waypoint_idx = 0
        self._prev_x = self._prev_y = 0.0

    @property
    def waypoints(self) -> np.ndarray:
        """The current plan's waypoints (K, 2)."""
        return np.asarray(self._waypoints, dtype=np.float64).reshape(-1, 2)

    @property
    def waypoint_index(self) -> int:
        return self._waypoint_idx

    def _new_target(self, start: np.ndarray, target: np.ndarray) -> None:
        """Plan the waypoints from the gridified start to the gridified target."""
        start_cell, target_cell = gridify(start), gridify(target)
        waypoints = []
        if target_cell not in self._distances:
            self._distances[target_cell] = grid_distances(self._grid, target_cell)
        for cell in grid_path(self._grid, start_cell, target_cell, self._distances[target_cell]):
            if cell == target_cell:
                waypoints.append((float(cell[0]), float(cell[1])))
            else:
                jitter = self._rng.uniform(size=2) * _JITTER
                waypoints.append((cell[0] - float(jitter[0]), cell[1] - float(jitter[1])))
        self._waypoints = waypoints
        self._waypoint_idx = 0
        self._target = target_cell
        self._prev_x, self._prev_y = float(start_cell[0]), float(start_cell[1])

    def get_action(self, location: np.ndarray, velocity: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, bool]:
        """PD action (2,) towards the current waypoint, clipped to [-1, 1], and whether the target is solved."""
        cell = gridify(target)
        if self._target is None or math.hypot(self._target[0] - cell[0], self._target[1] - cell[1]) > 1e-3:
            self._new_target(location, target)
        x, y = float(location[0]), float(location[1])
        tx, ty = self._target
        moved = math.hypot(self._prev_x - x, self._prev_y - y)
        not_solved = math.hypot(x - tx, y - ty) >= self.solve_thresh or moved >= self.vel_thresh
        wx, wy = self._waypoints[self._waypoint_idx] if not_solved else (float(tx), float(ty))
        ax = self.p_gain * (wx - x) + self.d_gain * float(velocity[0])
        ay = self.p_gain * (wy - y) + self.d_gain * float(velocity[1])
        if (
            not_solved
            and math.hypot(x - wx, y - wy) < self.solve_thresh
            and moved < self.vel_thresh
            and self._waypoint_idx < len(self._waypoints) - 1
        ):
            self._waypoint_idx += 1
        self._prev_x, self._prev_y = x, y
        action = np.array((min(max(ax, -1.0), 1.0), min(max(ay, -1.0), 1.0)))
        return action, not not_solved
