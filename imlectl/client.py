"""A small client of `imlectl serve` (docs/deploy.md, "imlectl serve"): REQ socket, JSON messages.

    with PlanClient("tcp://127.0.0.1:5555") as client:
        reply = client.plan(state=[0, 0, 0, 0], goal=[4, 0], pedestrians=[[2, 0.5, -1, 0]])
        robot.apply(reply.control)

A request that gets no reply within `timeout_ms` raises `TimeoutError`; the socket is then replaced (a REQ socket
cannot send again before it has a reply), so the next request goes out on a fresh connection.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import zmq


class ServerError(RuntimeError):
    """The server answered with an `error` reply."""


@dataclass(frozen=True)
class PlanReply:
    """A `plan` reply (imlectl/serve/protocol.py)."""

    trajectory: np.ndarray  # (H, 4) [x, y, ux, uy]
    control: np.ndarray  # (2,) the control to apply now
    stale: bool  # the previous plan shifted: the planner missed the deadline
    late: bool  # sent after the deadline (the first plan, which has no previous plan to shift)
    planned_at: float
    timings: dict[str, float]
    request_id: Any = None


class PlanClient:
    """Requests plans from one server."""

    def __init__(self, address: str, timeout_ms: int = 1000):
        self.address = address
        self.timeout_ms = timeout_ms
        self._context = zmq.Context.instance()
        self._socket = self._connect()

    def _connect(self) -> zmq.Socket:
        socket = self._context.socket(zmq.REQ)
        socket.setsockopt(zmq.LINGER, 0)
        socket.connect(self.address)
        return socket

    def request(self, message: dict[str, Any]) -> dict[str, Any]:
        """Send one request and return the reply; ServerError for an `error` reply, TimeoutError for none."""
        return self.request_raw(json.dumps(message, allow_nan=False).encode())

    def request_raw(self, payload: bytes) -> dict[str, Any]:
        """Send raw bytes as a request (the server's error replies to bad input are tested with this)."""
        self._socket.send(payload)
        if not self._socket.poll(self.timeout_ms, zmq.POLLIN):
            self._socket.close(linger=0)
            self._socket = self._connect()
            raise TimeoutError(f"no reply from {self.address} within {self.timeout_ms} ms")
        reply = json.loads(self._socket.recv())
        if reply.get("type") == "error":
            raise ServerError(reply["error"])
        return reply

    def plan(
        self,
        state: Sequence[float],
        goal: Sequence[float],
        pedestrians: Sequence[Sequence[float]] = (),
        *,
        history: Sequence[Sequence[float]] | None = None,
        stamp: float | None = None,
        steps_left: int | None = None,
        request_id: Any = None,
    ) -> PlanReply:
        """A plan for the robot at `state` [x, y, vx, vy] toward `goal` [x, y] among `pedestrians` [[x, y, vx, vy]]."""
        message: dict[str, Any] = {
            "type": "plan",
            "id": request_id,
            "state": [float(v) for v in state],
            "goal": [float(v) for v in goal],
            "pedestrians": [[float(v) for v in row] for row in pedestrians],
        }
        if history is not None:
            message["history"] = [[float(v) for v in row] for row in history]
        if stamp is not None:
            message["stamp"] = float(stamp)
        if steps_left is not None:
            message["steps_left"] = int(steps_left)
        reply = self.request(message)
        return PlanReply(
            np.asarray(reply["trajectory"], np.float32),
            np.asarray(reply["control"], np.float32),
            bool(reply["stale"]),
            bool(reply["late"]),
            float(reply["planned_at"]),
            dict(reply["timings"]),
            reply.get("id"),
        )

    def ping(self) -> dict[str, Any]:
        """The server's planner name, candidates, horizon, dt and rate."""
        return self.request({"type": "ping"})

    def reset(self) -> None:
        """Start a new episode: the server forgets its warm start and the kept history."""
        self.request({"type": "reset"})

    def close(self) -> None:
        self._socket.close(linger=0)

    def __enter__(self) -> PlanClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
