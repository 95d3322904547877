"""One robot's planning state behind the server: the planner, its warm start and the robot's kept history.

`PlanningSession.plan(request, now)` builds the navigation context from a request (imlectl/serve/protocol.py)
and plans; the plan becomes the warm start of the next request, shifted by the seconds between them.
`PlanningSession.shifted(state, now)` is the previous plan from `now` on, re-anchored at the robot's state: the
answer when the planner misses the deadline. Thread-safe: the server plans on a worker thread. Imports no torch:
the planner's `random_source` makes the session's seeded generator (torch's, or numpy's for the ONNX planner).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Final

import numpy as np

from imlectl.errors import ConfigError
from imlectl.models.nav_condition import DEFAULT_HISTORY
from imlectl.planners.base import Plan
from imlectl.planners.nav_base import NavigationPlanner, NavPlanContext, shifted_controls
from imlectl.serve.protocol import PlanRequest, ProtocolError

KEPT_HISTORY_S: Final[float] = 30.0  # robot states kept for histories the client does not send
DEFAULT_HORIZON: Final[int] = 20  # the grid of planners without a checkpoint (straight, mppi): the UCY windows'
DEFAULT_DT_S: Final[float] = 0.4


@dataclass(frozen=True)
class ServedPlan:
    """A plan as served: H rows [x, y, ux, uy] from the robot's state, and what made it."""

    trajectory: np.ndarray  # (H, 4)
    candidates: np.ndarray  # (K, H, 4)
    planned_at: float  # the stamp (seconds) it was planned for
    generate_ms: float
    refine_ms: float
    select_ms: float
    wall_ms: float

    @property
    def control(self) -> np.ndarray:
        """The control to apply now, [ux, uy]."""
        return self.trajectory[0, 2:4]


class PlanningSession:
    """A planner with its warm start and the robot's history (module docstring)."""

    def __init__(self, planner: NavigationPlanner, horizon: int, dt_s: float, radius_m: float, seed: int):
        self.planner = planner
        self.horizon = horizon
        self.dt_s = dt_s
        self.radius_m = radius_m
        self._generator = planner.random_source(seed)
        self._lock = threading.Lock()
        self._last: tuple[Plan, float] | None = None  # the previous plan and its stamp, replaced as one
        self._states: deque[tuple[float, np.ndarray]] = deque()

    def reset(self) -> None:
        """Forget the warm start and the kept history (a new episode)."""
        with self._lock:
            self._last = None
            self._states.clear()
            self.planner.reset()

    def plan(self, request: PlanRequest, now: float) -> ServedPlan:
        """Plan from `request` at stamp `now` (seconds); the plan becomes the warm start."""
        with self._lock:
            ctx = self._context(request, now)
            plan = self.planner.plan(ctx, generator=self._generator)
            self._last = (plan, now)
        t = plan.timings
        return ServedPlan(
            plan.trajectory[0], plan.candidates[0], now, t.generate_ms, t.refine_ms, t.select_ms, t.total_ms
        )

    @property
    def has_plan(self) -> bool:
        """Whether there is a previous plan to shift (none before the first plan and after a reset)."""
        return self._last is not None

    def shifted(self, state: np.ndarray, now: float) -> ServedPlan:
        """The previous plan's controls from `now` on, integrated from `state` (only when `has_plan`)."""
        last = self._last
        if last is None:
            raise RuntimeError("no previous plan to shift")
        previous, planned_at = last
        controls = shifted_controls(previous, max(0.0, now - planned_at), self.dt_s, self.horizon)[0]
        positions = state[:2] + self.dt_s * np.cumsum(controls, axis=0)
        trajectory = np.concatenate([positions, controls], axis=1).astype(np.float32)
        return ServedPlan(trajectory, previous.candidates[0], planned_at, 0.0, 0.0, 0.0, 0.0)

    def _context(self, request: PlanRequest, now: float) -> NavPlanContext:
        if request.steps_left is not None and not 0 < request.steps_left <= self.horizon:
            raise ProtocolError(f"steps_left must be in 1..{self.horizon} (the horizon), got {request.steps_left}")
        history = request.history
        if history is not None and not np.allclose(history[-1], request.state, atol=1e-4):
            raise ProtocolError("history must end at the request's state")
        self._keep(request.state, now)
        if history is None:
            history = self._history(now)
        pedestrians, last = request.pedestrians, self._last
        return NavPlanContext(
            observation=request.state[None],
            goal=request.goal[None],
            previous=None if last is None else last[0],
            neighbours=pedestrians[None],
            neighbour_mask=np.ones((1, len(pedestrians)), bool),
            ego_history=history[None],
            radius_m=self.radius_m,
            horizon=self.horizon,
            dt_s=self.dt_s,
            previous_shift_s=0.0 if last is None else max(0.0, now - last[1]),
            steps_left=request.steps_left,
        )

    def _keep(self, state: np.ndarray, now: float) -> None:
        if self._states and now < self._states[-1][0]:
            self._states.clear()  # the robot's clock went back: a new episode
        self._states.append((now, state.copy()))
        while self._states and self._states[0][0] < now - KEPT_HISTORY_S:
            self._states.popleft()

    def _history(self, now: float) -> np.ndarray:
        """The kept states at dt steps back from `now` (the latest at or before each), oldest first; shorter while
        the robot has not been served for P dt yet (the condition repeats the oldest row)."""
        stamps = np.array([s for s, _ in self._states])
        rows = []
        for back in range(DEFAULT_HISTORY, -1, -1):
            index = int(np.searchsorted(stamps, now - back * self.dt_s + 1e-9, side="right")) - 1
            if index >= 0:
                rows.append(index)
        return np.stack([self._states[i][1] for i in rows]).astype(np.float32)


def open_session(
    planner: NavigationPlanner, *, horizon: int | None, dt_s: float | None, radius_m: float, seed: int
) -> PlanningSession:
    """A session for `planner` on its checkpoint's time grid (or `horizon` / `dt_s` for planners on any grid),
    warmed up: a few untimed plans with no, one and several pedestrians, cold and warm-started, so that no
    one-off cost (a compiled graph's first call) falls on a robot's request."""
    grid_h, grid_dt = planner.horizon, planner.dt_s
    if grid_h is not None and grid_dt is not None:
        if (horizon is not None and horizon != grid_h) or (dt_s is not None and abs(dt_s - grid_dt) > 1e-9):
            raise ConfigError(f"the checkpoint plans H {grid_h} at dt {grid_dt:g} s; leave `horizon` and `dt` unset")
        horizon, dt_s = grid_h, grid_dt
    horizon, dt_s = horizon or DEFAULT_HORIZON, dt_s or DEFAULT_DT_S
    if horizon < 1 or not dt_s > 0:
        raise ConfigError(f"`horizon` must be >= 1 and `dt` > 0, got {horizon} and {dt_s}")
    session = PlanningSession(planner, horizon, dt_s, radius_m, seed)
    reach = horizon * dt_s
    for count in (0, 1, 3):
        pedestrians = np.array([[reach / 2, 0.3 * k, -1.0, 0.0] for k in range(count)], np.float32).reshape(-1, 4)
        request = PlanRequest(
            np.zeros(4, np.float32), np.array([reach, 0.0], np.float32), pedestrians, None, None, None
        )
        session.plan(request, 0.0)
        session.plan(request, dt_s)
        session.reset()
    return session
