"""`imlectl export mcap`: a navigation evaluation as an MCAP file for Foxglove (mcap's Writer, JSON encoding).

Scenes are played one after the other on one timeline (each lasts H dt seconds of data time plus a 1 s gap)
in frame "world" (metres). Topics, all `foxglove.SceneUpdate` (Foxglove's 3D panel), except the last:
- `/ucy/pedestrians`: one sphere per present ground-truth pedestrian at every data step (diameter 2 r);
- `/ucy/robot`: the robot (a sphere) and the path driven so far, at every data step;
- `/ucy/goal`: the goal, once per scene;
- `/ucy/plan/candidates`: every candidate of the scene's first plan (thin line strips), once per scene;
- `/ucy/plan/chosen`: the chosen plan, once per scene;
- `/ucy/scene` (`imlectl.NavScene`): the window id, scene name and metrics of the scene.
Each scene starts with a deletion of all entities, so scenes do not overlap. The JSON schemas are the subset
of Foxglove's SceneUpdate schema (github.com/foxglove/schemas, jsonschema/SceneUpdate.json) that is used here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Final

from mcap.writer import Writer

from imlectl.artifacts import atomic_file
from imlectl.artifacts.atomic import check_output_file
from imlectl.evaluation.navigation import read_navigation_evaluation
from imlectl.reports.scene_update import (
    SCENE_UPDATE_SCHEMA,
    TOPICS,
    candidates_update,
    chosen_update,
    clear_all,
    goal_update,
    pedestrians_update,
    robot_update,
)

SCENE_GAP_S: Final[float] = 1.0

NAV_SCENE_SCHEMA: Final[dict[str, Any]] = {
    "title": "imlectl.NavScene",
    "description": "One evaluated navigation scene: its identity and metrics",
    "type": "object",
    "properties": {
        "scene_index": {"type": "integer"},
        "window_id": {"type": "integer"},
        "scene": {"type": "string"},
        "planner": {"type": "string"},
        "radius_m": {"type": "number"},
        "metrics": {"type": "object"},
    },
}


def _json(record: dict[str, Any]) -> bytes:
    return json.dumps(record, separators=(",", ":"), allow_nan=False).encode()


def export_mcap(evaluation_path: Path, out_file: Path) -> Path:
    """Write navigation evaluation `evaluation_path` as MCAP `out_file` (atomically); returns its path."""
    check_output_file(Path(out_file), ".mcap", [evaluation_path])
    evaluation = read_navigation_evaluation(evaluation_path)
    roll = evaluation.rollouts
    dt = float(evaluation.config["dt_s"])
    radius = float(evaluation.config["radius_m"])
    scenes = evaluation.scenes.to_pylist()
    horizon = roll["paths"].shape[1] - 1
    scene_ns = int(round((horizon * dt + SCENE_GAP_S) * 1e9))
    step_ns = int(round(dt * 1e9))
    out_file = Path(out_file)
    with atomic_file(out_file, ".mcap", [evaluation_path]) as tmp, open(tmp, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="imlectl")
        update = writer.register_schema("foxglove.SceneUpdate", "jsonschema", _json(SCENE_UPDATE_SCHEMA))
        info = writer.register_schema("imlectl.NavScene", "jsonschema", _json(NAV_SCENE_SCHEMA))
        channels = {topic: writer.register_channel(topic, "json", update) for topic in TOPICS}
        channels["/ucy/scene"] = writer.register_channel("/ucy/scene", "json", info)

        def emit(topic: str, t_ns: int, record: dict[str, Any]) -> None:
            writer.add_message(channels[topic], log_time=t_ns, data=_json(record), publish_time=t_ns)

        for i, row in enumerate(scenes):
            t0 = i * scene_ns
            for topic in TOPICS:
                emit(topic, t0, clear_all(t0))
            metrics = {
                k: None if isinstance(v, float) and not math.isfinite(v) else v
                for k, v in row.items()
                if k not in ("scene_index", "window_id", "scene", "scene_set")
            }
            emit(
                "/ucy/scene",
                t0,
                {
                    "scene_index": i,
                    "window_id": int(row["window_id"]),
                    "scene": row["scene"],
                    "planner": evaluation.config["planner"],
                    "radius_m": radius,
                    "metrics": metrics,
                },
            )
            emit("/ucy/goal", t0, goal_update(t0, roll["goals"][i]))
            emit("/ucy/plan/candidates", t0, candidates_update(t0, roll["candidates"][i]))
            emit("/ucy/plan/chosen", t0, chosen_update(t0, roll["start_states"][i], roll["plans"][i]))
            path = roll["paths"][i]
            peds, mask = roll["pedestrians"][i], roll["pedestrian_mask"][i]
            for t in range(horizon + 1):
                tn = t0 + t * step_ns
                emit("/ucy/pedestrians", tn, pedestrians_update(tn, peds[mask[:, t], t, :2], radius))
                emit("/ucy/robot", tn, robot_update(tn, path[: t + 1], radius))
        writer.finish()
    return out_file
