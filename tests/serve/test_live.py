"""`serve --foxglove`: a Foxglove WebSocket client sees the export mcap topics and receives the served plan."""

from __future__ import annotations

import json
import struct

import numpy as np
from websockets.sync.client import connect

from imlectl.reports.scene_update import TOPICS
from imlectl.serve.live import LiveView
from imlectl.serve.protocol import PlanRequest
from imlectl.serve.session import ServedPlan

SUBPROTOCOL = "foxglove.sdk.v1"  # the Foxglove SDK server's WebSocket subprotocol
MESSAGE_DATA = 1  # binary opcode: subscription id (u32), log time (u64), payload


def test_a_foxglove_client_receives_each_plan_on_the_mcap_topics() -> None:
    live = LiveView("127.0.0.1", 0, radius_m=0.5)
    try:
        with connect(f"ws://127.0.0.1:{live.port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
            channels: dict[str, int] = {}
            while len(channels) < len(TOPICS):
                message = json.loads(ws.recv(timeout=10))
                if message["op"] == "advertise":
                    channels |= {c["topic"]: c["id"] for c in message["channels"]}
            assert set(TOPICS) <= set(channels)
            topic_of = {i: topic for i, topic in enumerate(TOPICS)}
            subscriptions = [{"id": i, "channelId": channels[topic]} for i, topic in topic_of.items()]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            request = PlanRequest(
                np.array([0, 0, 1, 0], np.float32),
                np.array([4, 0], np.float32),
                np.array([[2, 0.5, -1, 0], [3, -1, 0, 1]], np.float32),
                None,
                None,
                None,
            )
            trajectory = np.stack([np.linspace(0.2, 4, 20), np.zeros(20), np.ones(20), np.zeros(20)], 1)
            plan = ServedPlan(trajectory.astype(np.float32), trajectory[None].repeat(3, 0), 0.0, 1.0, 0.0, 0.0, 1.0)
            received: dict[str, dict] = {}
            for _ in range(50):  # the subscription takes effect asynchronously: publish until all five arrive
                live.publish(request, plan)
                try:
                    while len(received) < len(TOPICS):
                        frame = ws.recv(timeout=0.2)
                        if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                            (subscription,) = struct.unpack_from("<I", frame, 1)
                            received[topic_of[subscription]] = json.loads(frame[13:])
                except TimeoutError:
                    continue
                break
    finally:
        live.close()
    assert set(received) == set(TOPICS)
    pedestrians = received["/ucy/pedestrians"]["entities"][0]["spheres"]
    assert [(s["pose"]["position"]["x"], s["size"]["x"]) for s in pedestrians] == [(2.0, 1.0), (3.0, 1.0)]
    chosen = received["/ucy/plan/chosen"]["entities"][0]["lines"][0]["points"]
    assert len(chosen) == 21 and chosen[-1]["x"] == 4.0  # from the robot's position through the 20 plan steps
    assert len(received["/ucy/plan/candidates"]["entities"][0]["lines"]) == 3
