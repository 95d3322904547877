"""The planning server's messages: one JSON object per ZeroMQ message, UTF-8 (docs/deploy.md, "imlectl serve").

Requests (`type`):
- `plan`: `state` [x, y, vx, vy] (world metres, m/s), `goal` [x, y], `pedestrians` [[x, y, vx, vy], ...] (zero or
  more, their latest tracked states), optional `history` [[x, y, vx, vy], ...] (the robot's past states at the
  planner's dt, oldest first, ending at `state`; without it the server keeps its own from earlier requests),
  optional `stamp` (seconds on the robot's clock, for the warm start's shift; default the server's clock),
  optional `steps_left` (steps to a fixed end, as the replan protocol plans), optional `id` (echoed).
- `ping`: the planner's name, horizon, dt, rate and candidate count come back.
- `reset`: forget the warm start and the kept history (a new episode).

Replies: `plan` with `trajectory` [[x, y, ux, uy], ...] (H rows, imlectl/planners/nav_base.py's layout),
`control` [ux, uy] to apply now, `stale` (true: the planner missed the deadline and this is the previous plan
shifted by the time since it was made), `planned_at` (the stamp the plan was made for) and `timings` (ms:
generate, refine, select, wall, and `server` from receipt to reply); `pong`; `reset`; and `error` with a one-line
`error` for any request the server cannot take (the server keeps serving).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from imlectl.errors import ImlectlError

MAX_REQUEST_BYTES: Final[int] = (
    256 * 1024
)  # default bound of one request (a plan request is ~100 B + ~40 B a pedestrian)
MAX_PEDESTRIANS: Final[int] = 256
STATE_DIM: Final[int] = 4  # x, y, vx, vy
REQUEST_TYPES: Final[tuple[str, ...]] = ("plan", "ping", "reset")


class ProtocolError(ImlectlError):
    """A request the server cannot take; answered with an `error` reply."""


@dataclass(frozen=True)
class PlanRequest:
    """A validated `plan` request (module docstring), float32 arrays."""

    state: np.ndarray  # (4,)
    goal: np.ndarray  # (2,)
    pedestrians: np.ndarray  # (M, 4), M >= 0
    history: np.ndarray | None  # (P + 1, 4) ending at `state`, or None
    stamp: float | None
    steps_left: int | None
    request_id: Any = None


@dataclass(frozen=True)
class ControlRequest:
    """A `ping` or `reset` request."""

    kind: str
    request_id: Any = None


def encode(message: dict[str, Any]) -> bytes:
    """One message as compact JSON (NaN and infinity refused)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode()


def decode(raw: bytes, max_bytes: int = MAX_REQUEST_BYTES) -> dict[str, Any]:
    """The JSON object in `raw`; ProtocolError when it is too large, not UTF-8 JSON, or not an object."""
    if len(raw) > max_bytes:
        raise ProtocolError(f"request of {len(raw):,} bytes exceeds the limit of {max_bytes:,}")
    try:
        message = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"not a JSON message: {exc}") from None
    if not isinstance(message, dict):
        raise ProtocolError(f"a request is a JSON object, got {type(message).__name__}")
    return message


def parse_request(raw: bytes, max_bytes: int = MAX_REQUEST_BYTES) -> PlanRequest | ControlRequest:
    """A request from its bytes; ProtocolError naming the first thing wrong with it."""
    message = decode(raw, max_bytes)
    kind = message.get("type")
    if kind not in REQUEST_TYPES:
        raise ProtocolError(f"request type must be one of {', '.join(REQUEST_TYPES)}, got {kind!r}")
    request_id = message.get("id")
    if kind != "plan":
        return ControlRequest(kind, request_id)
    state = _array(message, "state", (STATE_DIM,))
    goal = _array(message, "goal", (2,))
    pedestrians = _array(message, "pedestrians", (None, STATE_DIM), empty_rows=True)
    if len(pedestrians) > MAX_PEDESTRIANS:
        raise ProtocolError(f"pedestrians: at most {MAX_PEDESTRIANS}, got {len(pedestrians)}")
    history = _array(message, "history", (None, STATE_DIM)) if message.get("history") is not None else None
    stamp = message.get("stamp")
    if stamp is not None and not (_is_number(stamp) and math.isfinite(stamp)):
        raise ProtocolError(f"stamp must be a finite number of seconds, got {stamp!r}")
    steps_left = message.get("steps_left")
    if steps_left is not None and not (isinstance(steps_left, int) and not isinstance(steps_left, bool)):
        raise ProtocolError(f"steps_left must be an integer, got {steps_left!r}")
    return PlanRequest(
        state, goal, pedestrians, history, None if stamp is None else float(stamp), steps_left, request_id
    )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _array(message: dict[str, Any], key: str, shape: tuple[int | None, ...], empty_rows: bool = False) -> np.ndarray:
    """message[key] as a finite float32 array of `shape` (None: any length)."""
    if key not in message:
        raise ProtocolError(f"a plan request needs {key!r}")
    value = message[key]
    if empty_rows and value == []:
        return np.zeros((0, shape[-1]), np.float32)
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError):
        raise ProtocolError(f"{key} must be numbers of shape {_shape_text(shape)}") from None
    wrong = array.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
    )
    if wrong:
        raise ProtocolError(f"{key} must have shape {_shape_text(shape)}, got {list(array.shape)}")
    if len(shape) == 2 and not empty_rows and array.shape[0] == 0:
        raise ProtocolError(f"{key} must have at least one row")
    if not np.isfinite(array).all():
        raise ProtocolError(f"{key} must be finite numbers")
    return array


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "[" + ", ".join("N" if n is None else str(n) for n in shape) + "]"


def error_reply(message: str, request_id: Any = None) -> dict[str, Any]:
    """The reply to a request the server could not take."""
    return {"type": "error", "id": request_id, "error": message}
