"""`imlectl serve` on 127.0.0.1: plans from a tiny checkpoint, error replies, deadlines, vanished clients, SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import zmq
from nav_helpers import small_windows, tiny_nav_run

from imlectl.client import PlanClient, ServerError
from imlectl.errors import ConfigError
from imlectl.evaluation.navigation import load_eval_scenes
from imlectl.models.nav_condition import DEFAULT_HISTORY
from imlectl.planners.base import Plan
from imlectl.planners.nav_base import NavigationPlanner, NavPlanContext
from imlectl.planners.registry import build_planner
from imlectl.serve.protocol import PlanRequest
from imlectl.serve.replay import replay
from imlectl.serve.server import PlanServer, ServeConfig
from imlectl.serve.session import PlanningSession, open_session

ANY_PORT = "tcp://127.0.0.1:*"


@contextmanager
def running(session: PlanningSession, rate_hz: float = 50.0, **config: object) -> Iterator[PlanServer]:
    """A server on a free port, answering in a thread until the block ends."""
    server = PlanServer(session, ServeConfig(bind=ANY_PORT, rate_hz=rate_hz, **config), log=lambda _: None)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.stop()
        thread.join(timeout=30)
        assert not thread.is_alive()


def mppi_session() -> PlanningSession:
    return open_session(build_planner("mppi", None), horizon=None, dt_s=None, radius_m=0.5, seed=0)


class SlowPlanner(NavigationPlanner):
    """The straight planner behind a fixed delay: a planner that misses a 50 Hz deadline on purpose."""

    def __init__(self, delay_s: float):
        self.inner = build_planner("straight", None)
        self.name, self.num_candidates, self.cost = "slow-straight", 1, self.inner.cost
        self.delay_s = delay_s

    def plan(self, ctx: NavPlanContext, *, generator: object = None) -> Plan:
        time.sleep(self.delay_s)
        return self.inner.plan(ctx)


PEDESTRIAN = [[2.0, 0.2, -1.0, 0.0]]


def test_plans_from_a_tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory, project_data: Path) -> None:
    run = tiny_nav_run(tmp_path_factory, project_data)
    planner = build_planner("imle-mppi", run, 8)
    session = open_session(planner, horizon=None, dt_s=None, radius_m=0.5, seed=0)
    with running(session, rate_hz=2.0) as server, PlanClient(server.address, timeout_ms=20_000) as client:
        pong = client.ping()
        assert (pong["planner"], pong["candidates"], pong["horizon"], pong["dt"]) == ("imle-mppi", 8, 20, 0.4)
        first = client.plan([0, 0, 0.5, 0], [4, 0], PEDESTRIAN, stamp=0.0, request_id=7)
        second = client.plan([0.2, 0, 0.5, 0], [4, 0], PEDESTRIAN, stamp=0.4)
    assert first.request_id == 7 and first.trajectory.shape == (20, 4)
    assert np.allclose(first.control, first.trajectory[0, 2:4])
    # rows are [p_{t+1}, u_t] from the robot's state: p_1 = p_0 + dt u_0
    assert np.allclose(first.trajectory[0, :2], [0, 0] + 0.4 * first.control, atol=1e-4)
    assert not first.stale and first.planned_at == 0.0 and second.planned_at == 0.4
    assert first.timings["generate_ms"] > 0 and first.timings["server_ms"] >= first.timings["wall_ms"]


def test_bad_requests_get_error_replies_and_the_server_keeps_serving() -> None:
    with running(mppi_session()) as server, PlanClient(server.address, timeout_ms=20_000) as client:
        bad = {
            b"not json": "not a JSON message",
            b"[1, 2]": "a request is a JSON object",
            json.dumps({"type": "fly"}).encode(): "request type must be one of plan, ping, reset",
            json.dumps({"type": "plan", "state": [0, 0, 0], "goal": [1, 0], "pedestrians": []}).encode(): (
                "state must have shape [4], got [3]"
            ),
            json.dumps({"type": "plan", "state": [0, 0, 0, 0], "goal": [1, 0], "pedestrians": [[1, 2]]}).encode(): (
                "pedestrians must have shape [N, 4], got [1, 2]"
            ),
            json.dumps({"type": "plan", "state": [0, 0, 0, 0], "pedestrians": []}).encode(): "needs 'goal'",
            b'{"type": "plan", "state": [0, 0, NaN, 0], "goal": [1, 0], "pedestrians": []}': "finite",
            json.dumps({"type": "plan", "pad": "x" * 300_000}).encode(): "exceeds the limit of 262,144",
        }
        for payload, message in bad.items():
            with pytest.raises(ServerError, match=message.replace("[", r"\[").replace("]", r"\]")):
                client.request_raw(payload)
        reply = client.plan([0, 0, 0, 0], [4, 0], PEDESTRIAN)
    assert reply.trajectory.shape == (20, 4)
    assert server.metrics.total_errors == len(bad)


def test_a_vanished_client_does_not_stall_the_next() -> None:
    with running(mppi_session()) as server:
        context = zmq.Context.instance()
        for _ in range(3):  # ask and go away before the reply
            gone = context.socket(zmq.REQ)
            gone.connect(server.address)
            gone.send(json.dumps({"type": "plan", "state": [0, 0, 0, 0], "goal": [4, 0], "pedestrians": []}).encode())
            gone.close(linger=0)
        with PlanClient(server.address, timeout_ms=20_000) as client:
            assert client.plan([0, 0, 0, 0], [4, 0], PEDESTRIAN).trajectory.shape == (20, 4)


def test_a_missed_deadline_is_answered_with_the_previous_plan_shifted() -> None:
    session = open_session(SlowPlanner(0.3), horizon=20, dt_s=0.4, radius_m=0.5, seed=0)
    with running(session, rate_hz=50.0) as server, PlanClient(server.address, timeout_ms=20_000) as client:
        first = client.plan([0, 0, 0, 0], [8, 0], [], stamp=0.0)  # nothing to shift yet: waits, flagged late
        shifted = client.plan([0.5, 0, 1, 0], [8, 0], [], stamp=0.5)  # the planner takes 0.3 s: stale
        time.sleep(0.5)  # the late plan (for stamp 0.5) is done by now
        fresh = client.plan([0.6, 0, 1, 0], [8, 0], [], stamp=0.6)
    raw_first = first.trajectory
    assert not first.stale and first.late and first.timings["server_ms"] > 20
    assert shifted.stale and shifted.planned_at == 0.0
    # the previous plan's controls from 0.5 s on (one 0.4 s step in), integrated from the new state
    assert np.allclose(shifted.trajectory[:-1, 2:4], raw_first[1:, 2:4])
    assert np.allclose(shifted.trajectory[0, :2], [0.5, 0] + 0.4 * raw_first[1, 2:4], atol=1e-5)
    assert fresh.stale and fresh.planned_at == 0.5  # the late plan became the previous one
    assert (server.metrics.total_plans, server.metrics.total_stale) == (3, 2)


def test_history_is_kept_at_the_planners_dt() -> None:
    session = PlanningSession(build_planner("straight", None), horizon=20, dt_s=0.4, radius_m=0.5, seed=0)
    for k in range(25):  # 10 Hz requests over 2.4 s, x = the stamp
        state = np.array([0.1 * k, 0, 1, 0], np.float32)
        nobody = np.zeros((0, 4), np.float32)
        session.plan(PlanRequest(state, np.array([9, 0], np.float32), nobody, None, None, None), 0.1 * k)
    # every 0.4 s back from 2.4 s, P of them (DEFAULT_HISTORY) and the current state
    assert np.allclose(session._history(2.4)[:, 0], 2.4 - 0.4 * np.arange(DEFAULT_HISTORY, -1, -1), atol=1e-5)
    # early on, only the states seen so far: the condition pads by repeating the oldest
    assert np.allclose(session._history(0.5)[:, 0], [0.1, 0.5], atol=1e-5)


def test_replay_drives_recorded_scenes_against_the_server(
    tmp_path_factory: pytest.TempPathFactory, project_data: Path
) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    scenes = load_eval_scenes(windows, 2)
    session = open_session(build_planner("straight", None), horizon=20, dt_s=0.4, radius_m=0.5, seed=0)
    with running(session, rate_hz=100.0) as server, PlanClient(server.address, timeout_ms=20_000) as client:
        summary = replay(client, scenes, rate_hz=100.0, requests=850)
    # 8 s scenes at 100 Hz: 800 requests each, so the second scene plays 50
    assert (summary.requests, summary.scenes, summary.errors) == (850, 2, 0)
    assert summary.round_trip_p50_ms > 0 and summary.round_trip_p99_ms >= summary.round_trip_p50_ms
    assert 0 < summary.achieved_hz <= 110
    assert server.metrics.total_plans == 850


@pytest.mark.slow
def test_sigterm_stops_the_server_cleanly(tmp_path: Path) -> None:
    env = os.environ | {"PYTHONUNBUFFERED": "1", "COLUMNS": "300"}  # the address on one line
    command = [sys.executable, "-m", "imlectl", "serve", "--planner", "straight", "--bind", ANY_PORT]
    command += ["--threads", "1"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    address = None
    assert process.stdout is not None
    for line in process.stdout:
        if " on tcp://" in line:
            address = line.split(" on ")[1].split()[0]
            break
    assert address is not None, "the server did not start"
    with PlanClient(address, timeout_ms=60_000) as client:
        assert client.plan([0, 0, 0, 0], [4, 0], PEDESTRIAN).trajectory.shape == (20, 4)
    process.send_signal(signal.SIGTERM)
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 0
    assert "stopped: 1 plans" in output


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"rate_hz": 0.0}, "`rate` must be > 0"),
        ({"max_request_bytes": 10}, "`max_request_bytes` must be >= 1024"),
        ({"metrics_every_s": 0.0}, "`metrics_every` must be > 0"),
    ],
)
def test_bad_server_settings_are_refused(settings: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        ServeConfig(**settings)
