"""`imlectl serve --foxglove`: every plan the server makes, live in Foxglove (the Foxglove SDK's WebSocket server).

Open Foxglove, connect to `ws://HOST:PORT` (Foxglove WebSocket), and add a 3D panel: the topics and schemas are
those of `imlectl export mcap` (imlectl/reports/scene_update.py), `/ucy/pedestrians`, `/ucy/robot`, `/ucy/goal`,
`/ucy/plan/candidates` and `/ucy/plan/chosen`, stamped with the server's wall clock.
"""

from __future__ import annotations

import json
import time
from collections import deque
from typing import Final

import foxglove
import numpy as np

from imlectl.reports.scene_update import (
    SCENE_UPDATE_SCHEMA,
    TOPICS,
    candidates_update,
    chosen_update,
    goal_update,
    pedestrians_update,
    robot_update,
)
from imlectl.serve.protocol import PlanRequest
from imlectl.serve.session import ServedPlan

PATH_POINTS: Final[int] = 500  # robot positions kept for the driven path


class LiveView:
    """Publishes each served plan on the export mcap topics."""

    def __init__(self, host: str, port: int, radius_m: float):
        self.radius_m = radius_m
        self._server = foxglove.start_server(name="imlectl serve", host=host, port=port)
        schema = foxglove.Schema(
            name="foxglove.SceneUpdate", encoding="jsonschema", data=json.dumps(SCENE_UPDATE_SCHEMA).encode()
        )
        self._channels = {topic: foxglove.Channel(topic, schema=schema, message_encoding="json") for topic in TOPICS}
        self._path: deque[np.ndarray] = deque(maxlen=PATH_POINTS)

    @property
    def port(self) -> int:
        return self._server.port

    def publish(self, request: PlanRequest, plan: ServedPlan) -> None:
        """The request's scene and the plan made for it."""
        t_ns = time.time_ns()
        self._path.append(request.state[:2].copy())
        updates = {
            "/ucy/pedestrians": pedestrians_update(t_ns, request.pedestrians[:, :2], self.radius_m),
            "/ucy/robot": robot_update(t_ns, np.stack(self._path), self.radius_m),
            "/ucy/goal": goal_update(t_ns, request.goal),
            "/ucy/plan/candidates": candidates_update(t_ns, plan.candidates),
            "/ucy/plan/chosen": chosen_update(t_ns, request.state, plan.trajectory),
        }
        for topic, message in updates.items():
            self._channels[topic].log(message, log_time=t_ns)

    def reset(self) -> None:
        """A new episode: the driven path starts again."""
        self._path.clear()

    def close(self) -> None:
        self._server.stop()
