"""`imlectl serve`: a planning server on a ZeroMQ ROUTER socket (docs/deploy.md, "imlectl serve").

Clients connect REQ (or DEALER) sockets and send the JSON requests of imlectl/serve/protocol.py. The server
plans on one worker thread and waits for it until the deadline (1 / rate after the request arrived). A plan done
in time is the reply; otherwise the reply is the previous plan shifted to now, flagged `stale`, and the late
plan becomes the warm start when it is done. A request that comes while a late plan is still running is
answered the same way at once. Before the first plan there is nothing to shift: that reply waits for the plan
(flagged `late`, as is every reply sent after the deadline). ROUTER sockets drop replies to clients that went
away and never block on a slow one, so one bad client does not stall the others; malformed requests get an
`error` reply. SIGTERM or SIGINT stop the loop after the request in hand; a metrics line (rate, latency p50 /
p99, stale and late replies, errors) goes to stderr every `metrics_every_s` seconds and once at the end.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import Any, Final, Protocol

import numpy as np
import zmq

from imlectl.errors import ConfigError
from imlectl.serve.protocol import (
    MAX_REQUEST_BYTES,
    ControlRequest,
    PlanRequest,
    ProtocolError,
    encode,
    error_reply,
    parse_request,
)
from imlectl.serve.session import PlanningSession, ServedPlan

POLL_MS: Final[int] = 50  # how often the loop looks at the stop flag while idle
HARD_LIMIT_FACTOR: Final[int] = 16  # ZeroMQ drops a peer whose message exceeds this many times the request limit


class PlanListener(Protocol):
    """Told of every plan made in time and of every reset (the live view, imlectl/serve/live.py)."""

    def publish(self, request: PlanRequest, plan: ServedPlan) -> None: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class ServeConfig:
    """How the server listens and answers."""

    bind: str = "tcp://127.0.0.1:5555"
    rate_hz: float = 50.0  # the deadline is 1 / rate after a request arrives
    max_request_bytes: int = MAX_REQUEST_BYTES
    metrics_every_s: float = 5.0

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ConfigError(f"`rate` must be > 0, got {self.rate_hz}")
        if self.max_request_bytes < 1024:
            raise ConfigError(f"`max_request_bytes` must be >= 1024, got {self.max_request_bytes}")
        if not self.metrics_every_s > 0:
            raise ConfigError(f"`metrics_every` must be > 0, got {self.metrics_every_s}")


@dataclass
class ServeMetrics:
    """Counts since the last metrics line, and over the whole run."""

    latencies_ms: list[float] = field(default_factory=list)
    stale: int = 0
    late: int = 0
    errors: int = 0
    since: float = field(default_factory=time.monotonic)
    total_plans: int = 0
    total_stale: int = 0
    total_late: int = 0
    total_errors: int = 0

    def line(self, now: float) -> str:
        """One line: rate, latency p50 / p99, stale and late replies and errors since the last line."""
        span = max(now - self.since, 1e-9)
        count = len(self.latencies_ms)
        if count:
            p50, p99 = np.percentile(self.latencies_ms, [50, 99])
            latency = f"latency p50 {p50:.2f} ms, p99 {p99:.2f} ms"
        else:
            latency = "no plans"
        misses = f"{self.stale} stale, {self.late} late, {self.errors} errors"
        return f"serve: {count / span:.1f} plans/s over {span:.1f} s, {latency}, {misses}"

    def restart(self, now: float) -> None:
        self.total_plans += len(self.latencies_ms)
        self.total_stale += self.stale
        self.total_late += self.late
        self.total_errors += self.errors
        self.latencies_ms, self.stale, self.late, self.errors, self.since = [], 0, 0, 0, now


class PlanServer:
    """The server loop around one `PlanningSession` (module docstring)."""

    def __init__(
        self,
        session: PlanningSession,
        config: ServeConfig = ServeConfig(),
        *,
        log: Callable[[str], None] = print,
        listener: PlanListener | None = None,
    ):
        self.session = session
        self.config = config
        self.log = log
        self.listener = listener
        self.metrics = ServeMetrics()
        self._stop = threading.Event()
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.ROUTER)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.MAXMSGSIZE, config.max_request_bytes * HARD_LIMIT_FACTOR)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="imlectl-plan")
        self._running: Future[ServedPlan] | None = None
        self.address = self._bind(config.bind)

    def _bind(self, address: str) -> str:
        try:
            self._socket.bind(address)
        except zmq.ZMQError as exc:
            self.close()
            raise ProtocolError(f"cannot bind {address}: {exc}") from None
        return self._socket.getsockopt_string(zmq.LAST_ENDPOINT)

    def stop(self) -> None:
        """Ask the loop to end after the request in hand (safe from a signal handler or another thread)."""
        self._stop.set()

    def install_signal_handlers(self) -> None:
        """SIGTERM and SIGINT stop the loop gracefully."""
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: self.stop())

    def serve_forever(self) -> ServeMetrics:
        """Answer requests until `stop`; returns the whole run's counts."""
        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        try:
            while not self._stop.is_set():
                if poller.poll(POLL_MS):
                    self._answer(self._socket.recv_multipart())
                now = time.monotonic()
                if now - self.metrics.since >= self.config.metrics_every_s:
                    self.log(self.metrics.line(now))
                    self.metrics.restart(now)
        finally:
            now = time.monotonic()
            self.log(self.metrics.line(now))
            self.metrics.restart(now)
            self.close()
        return self.metrics

    def close(self) -> None:
        """Close the socket and wait for a plan still running."""
        self._worker.shutdown(wait=True)
        self._socket.close(linger=0)
        self._context.term()

    def _answer(self, frames: list[bytes]) -> None:
        received = time.monotonic()
        envelope, payload = frames[:-1], frames[-1]
        request_id: Any = None
        try:
            request = parse_request(payload, self.config.max_request_bytes)
            request_id = request.request_id
            reply = self._control(request) if isinstance(request, ControlRequest) else self._plan(request, received)
        except ProtocolError as exc:
            self.metrics.errors += 1
            reply = error_reply(str(exc), request_id)
        except Exception as exc:  # a planner failure answers the client and keeps the server up
            if self._running is not None and self._running.done():
                self._running = None
            self.metrics.errors += 1
            reply = error_reply(f"planner failed: {type(exc).__name__}: {exc}", request_id)
        self._socket.send_multipart([*envelope, encode(reply)], flags=zmq.NOBLOCK)

    def _control(self, request: ControlRequest) -> dict[str, Any]:
        if request.kind == "reset":
            if self._running is not None:
                self._running.result()
            self.session.reset()
            if self.listener is not None:
                self.listener.reset()
            return {"type": "reset", "id": request.request_id}
        planner = self.session.planner
        return {
            "type": "pong",
            "id": request.request_id,
            "planner": planner.name,
            "candidates": planner.num_candidates,
            "horizon": self.session.horizon,
            "dt": self.session.dt_s,
            "rate_hz": self.config.rate_hz,
        }

    def _plan(self, request: PlanRequest, received: float) -> dict[str, Any]:
        stamp = received if request.stamp is None else request.stamp
        deadline = received + 1.0 / self.config.rate_hz
        mine = self._running is None or self._running.done()  # else a late plan of an earlier request runs
        if mine:
            late_plan, self._running = self._running, None
            if late_plan is not None:
                late_plan.result()  # a late plan's failure surfaces here, answered as an error
            self._running = self._worker.submit(self.session.plan, request, stamp)
        running = self._running
        assert running is not None
        served: ServedPlan | None = None
        if mine:
            try:
                served = running.result(timeout=max(0.0, deadline - time.monotonic()))
            except FutureTimeout:
                served = None
        if served is None and not self.session.has_plan:
            first = running.result()  # nothing to shift before the first plan: wait for it
            if mine:
                served = first
        stale = served is None
        if served is None:
            served = self.session.shifted(request.state, stamp)
        else:
            self._running = None
            if self.listener is not None:
                self.listener.publish(request, served)
        server_ms = (time.monotonic() - received) * 1e3
        late = server_ms > 1e3 / self.config.rate_hz
        self.metrics.latencies_ms.append(server_ms)
        self.metrics.stale += stale
        self.metrics.late += late
        return {
            "type": "plan",
            "id": request.request_id,
            "trajectory": served.trajectory.tolist(),
            "control": served.control.tolist(),
            "stale": stale,
            "late": late,
            "planned_at": served.planned_at,
            "timings": {
                "generate_ms": served.generate_ms,
                "refine_ms": served.refine_ms,
                "select_ms": served.select_ms,
                "wall_ms": served.wall_ms,
                "server_ms": server_ms,
            },
        }
