"""MCAP export of a navigation evaluation, read back with mcap's reader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from nav_helpers import small_windows

from imlectl.evaluation.navigation import evaluate_navigation, write_navigation_evaluation
from imlectl.planners.registry import build_planner
from imlectl.reports.mcap_export import TOPICS, export_mcap


def test_export_and_read_back(tmp_path_factory: pytest.TempPathFactory, project_data: Path, tmp_path: Path) -> None:
    windows = small_windows(tmp_path_factory, project_data)
    results = evaluate_navigation(build_planner("mppi", None, num_candidates=8), windows, scenes=2, radius=0.5, seed=0)
    evaluation = tmp_path / "eval"
    write_navigation_evaluation(evaluation, results)
    out = export_mcap(evaluation, tmp_path / "nav.mcap")
    assert out == tmp_path / "nav.mcap" and not list(tmp_path.glob(".nav.mcap.tmp*"))

    messages: dict[str, list[dict]] = {}
    with open(out, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {"foxglove.SceneUpdate", "imlectl.NavScene"}
        assert all(s.encoding == "jsonschema" and json.loads(s.data)["type"] == "object" for s in schemas.values())
        assert {c.topic for c in summary.channels.values()} == {*TOPICS, "/ucy/scene"}
        assert all(c.message_encoding == "json" for c in summary.channels.values())
        for _schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append(json.loads(message.data))
    assert len(messages["/ucy/scene"]) == 2
    assert [m["window_id"] for m in messages["/ucy/scene"]] == results.scenes.window_id.tolist()
    # per scene: one clearing update, then one per data step t = 0..H
    assert len(messages["/ucy/pedestrians"]) == 2 * (1 + 21)
    _, mask = results.scenes.pedestrians()
    first_scene = messages["/ucy/pedestrians"][1:22]
    counts = [len(m["entities"][0]["spheres"]) for m in first_scene]
    np.testing.assert_array_equal(counts, mask[0].sum(0))
    candidates = [m for m in messages["/ucy/plan/candidates"] if m["entities"]]
    assert len(candidates) == 2 and len(candidates[0]["entities"][0]["lines"]) == 8
    chosen = [m for m in messages["/ucy/plan/chosen"] if m["entities"]][0]["entities"][0]["lines"][0]["points"]
    assert len(chosen) == 21
    np.testing.assert_allclose([chosen[-1]["x"], chosen[-1]["y"]], results.results[0].path[-1], atol=1e-4)
