"""`imlectl serve --replay WINDOWS`: a load generator that drives recorded UCY scenes against a running server.

Each scene is a closed loop in real time, as `eval --closed-loop` simulates it in-process: every 1 / rate seconds
the robot sends its state, its history (its P latest states at the data steps, the recorded ones and then its own,
followed by the current state), the goal and the
pedestrians recorded at that data step, applies the reply's control until the next request, and starts the next
scene when the window's H dt seconds are over. A request goes out at its tick, or at once when the previous reply
came after it; a reply that takes longer than the period is late, a `stale` one is the server's previous plan.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from imlectl.client import PlanClient
from imlectl.evaluation.navigation import NavScenes


@dataclass(frozen=True)
class ReplaySummary:
    """What the load generator measured."""

    requests: int
    scenes: int
    rate_hz: float  # asked for
    achieved_hz: float  # replies per wall-clock second
    round_trip_p50_ms: float
    round_trip_p99_ms: float
    server_p50_ms: float  # receipt to reply, as the server measured it
    late: int  # round trips longer than the period
    stale: int  # replies that were the previous plan shifted
    errors: int  # requests that got no reply in time or an error reply

    def record(self) -> dict[str, Any]:
        return asdict(self)


def replay(
    client: PlanClient,
    scenes: NavScenes,
    rate_hz: float,
    requests: int,
    progress: Callable[[int], None] | None = None,
) -> ReplaySummary:
    """Send `requests` plan requests at `rate_hz`, scene after scene (module docstring)."""
    period = 1.0 / rate_hz
    ticks = max(1, int(round(scenes.horizon * scenes.dt_s * rate_hz)))
    peds, mask = scenes.pedestrians()
    past = scenes.ego_history.shape[1] - 1  # P past states at the data steps, then the current one
    round_trips: list[float] = []
    server: list[float] = []
    late = stale = errors = sent = 0
    played = 0
    start = time.perf_counter()
    while sent < requests:
        i = played % len(scenes)
        played += 1
        client.reset()
        state = scenes.ego_history[i, -1].astype(np.float64).copy()
        history = [row.astype(np.float64) for row in scenes.ego_history[i]]
        episode_start = time.perf_counter()
        for k in range(min(ticks, requests - sent)):
            now = k * period
            step = min(int(np.floor(now / scenes.dt_s + 1e-9)) + scenes.observe_ahead, scenes.horizon)
            wait = episode_start + now - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            sent_at = time.perf_counter()
            try:
                reply = client.plan(
                    state,
                    scenes.goal[i],
                    peds[i, mask[i, :, step], step],
                    history=np.asarray([*history[-past:], state]),
                    stamp=now,
                )
            except (TimeoutError, RuntimeError):
                errors += 1
                control = np.zeros(2)
            else:
                round_trips.append((time.perf_counter() - sent_at) * 1e3)
                server.append(reply.timings["server_ms"])
                late += round_trips[-1] > period * 1e3
                stale += reply.stale
                control = reply.control.astype(np.float64)
            sent += 1
            if progress is not None:
                progress(1)
            before = int(np.floor(now / scenes.dt_s + 1e-9))
            state[:2] += period * control
            state[2:] = control
            if int(np.floor((now + period) / scenes.dt_s + 1e-9)) > before:
                history.append(state.copy())  # the robot's own state at each data step
    wall = time.perf_counter() - start
    p50, p99 = np.percentile(round_trips, [50, 99]) if round_trips else (float("nan"), float("nan"))
    return ReplaySummary(
        requests=sent,
        scenes=played,
        rate_hz=rate_hz,
        achieved_hz=len(round_trips) / wall,
        round_trip_p50_ms=float(p50),
        round_trip_p99_ms=float(p99),
        server_p50_ms=float(np.median(server)) if server else float("nan"),
        late=late,
        stale=stale,
        errors=errors,
    )
