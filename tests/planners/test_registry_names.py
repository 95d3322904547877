"""One planner name per family across domains: `cfm` plans Maze2D and navigation, `cfm-nav` is its alias."""

from __future__ import annotations

import pytest

from imlectl.errors import ConfigError
from imlectl.evaluation.bench import bench_cases, random_weight_preset, summarize_planning
from imlectl.evaluation.run import check_planner_for
from imlectl.planners.locomotion import LOCOMOTION_PLANNERS
from imlectl.planners.registry import MAZE2D, NAVIGATION, PLANNERS, planner_listing, planner_spec, planners_for


def test_cfm_plans_both_domains_and_aliases_are_not_listed_as_planners() -> None:
    assert "cfm" in planners_for(MAZE2D) and "cfm" in planners_for(NAVIGATION)
    assert "cfm-nav" not in planners_for(MAZE2D) + planners_for(NAVIGATION) + tuple(PLANNERS)
    assert planner_spec("cfm-nav") is planner_spec("cfm")
    assert planner_listing(["imle", "cfm", "cfm-mppi"]) == "imle, cfm (alias cfm-nav), cfm-mppi"
    with pytest.raises(ConfigError, match=r"unknown `planner` 'cfm-x'; known planners: .*cfm \(alias cfm-nav\)"):
        planner_spec("cfm-x")


def test_eval_takes_the_alias_on_either_domain() -> None:
    check_planner_for("ucy", "cfm-nav")
    check_planner_for("maze2d-umaze", "cfm-nav")
    check_planner_for("ucy", "cfm")
    with pytest.raises(ConfigError, match=r"does not plan `task` maze2d-umaze; its planners: .*cfm \(alias cfm-nav\)"):
        check_planner_for("maze2d-umaze", "cobl")


def test_bench_names_the_planner_an_alias_names() -> None:
    cases = bench_cases(["cfm-nav"], [1, 2], ["fp32"], ["eager"])
    assert [(c.planner, c.batch, c.graph) for c in cases] == [("cfm", 1, "eager"), ("cfm", 2, "eager")]
    rows = {
        "planner": ["cfm", "cfm"], "batch": [1, 2], "dtype": ["fp32"] * 2, "graph": ["eager"] * 2,
        "layout": ["channels-first"] * 2, "wall_ms": [2.0, 4.0], "generate_ms": [1.0, 2.0],
        "refine_ms": [0.0, 0.0], "select_ms": [1.0, 2.0],
    }  # fmt: skip
    summary = summarize_planning(rows, "cfm-nav")
    assert [s["ratio_to_cfm"] for s in summary] == [1.0, 1.0]


def test_random_weight_networks_come_from_the_familys_bench_preset() -> None:
    assert random_weight_preset("maze2d", "imle") == ("imle", "maze2d-umaze")
    assert random_weight_preset("maze2d", "imle-onnx") == ("imle", "maze2d-umaze")
    assert random_weight_preset("maze2d", "diffuser") == ("diffusion", "diffuser-maze2d-umaze")
    assert random_weight_preset("maze2d", "cfm-nav") == ("cfm", "cfm-maze2d-umaze")
    assert random_weight_preset("maze2d", "straight") is None and random_weight_preset("nav", "cfm") is None


def test_locomotion_planners_are_the_families() -> None:
    assert LOCOMOTION_PLANNERS == ("imle", "diffuser")
