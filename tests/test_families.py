"""The model families' specs (imlectl/families.py): one table, the layers' callables, the family rules, presets."""

from __future__ import annotations

import dataclasses

import pytest

from imlectl.config import resolve_preset
from imlectl.errors import ConfigError
from imlectl.families import (
    FAMILIES,
    PLANNER_ALIASES,
    canonical_planner,
    family_config,
    family_spec,
    resolve,
    selection_boundary,
)

SMALL_SELECTION = ["imle.select_size=16"]  # below train.batch_size 32: cIMLE selects less than a mini-batch


def test_one_spec_per_family_and_frozen() -> None:
    assert list(FAMILIES) == ["imle", "diffusion", "cfm", "value"]
    assert [spec.section for spec in FAMILIES.values()] == ["imle", "diffusion", "flow", "value"]
    spec = family_spec("cfm")
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.navigation = False  # type: ignore[misc]
    with pytest.raises(TypeError):
        spec.presets["nav-h40"] = "cfm-nav-h40"  # type: ignore[index]
    with pytest.raises(ConfigError, match="unknown model family 'gan'; known: imle, diffusion, cfm, value"):
        family_spec("gan")


def test_each_layer_resolves_its_own_callables() -> None:
    from imlectl.models.registry import network_builder

    for spec in FAMILIES.values():
        builder = network_builder(spec.name)
        assert callable(builder) and builder.__module__.startswith("imlectl.models.")
        objective = resolve(spec.objective, "imlectl.training")
        assert isinstance(objective, type) and callable(objective.loss)
        with pytest.raises(ValueError, match="under imlectl.models"):
            resolve(spec.objective, "imlectl.models")  # the models layer never imports training
    with pytest.raises(ValueError, match="'module:attribute'"):
        resolve("imlectl.models.imle.IMLEGenerator", "imlectl.models")


def test_the_cimle_rules_are_the_imle_familys_alone() -> None:
    assert resolve_preset("maze2d-umaze", SMALL_SELECTION).imle.select_size == 16  # RunConfig: every family's rules
    assert family_config("diffusion", "diffuser-maze2d-umaze", SMALL_SELECTION).imle.select_size == 16
    with pytest.raises(ConfigError, match="imle.select_size must be >= train.batch_size"):
        family_config("imle", "maze2d-umaze", SMALL_SELECTION)
    uneven = ["imle.inner_steps=7", "imle.select_size=64"]
    with pytest.raises(ConfigError, match="multiple of imle.inner_steps"):
        family_config("imle", "maze2d-umaze", uneven)
    assert family_config("cfm", "cfm-maze2d-umaze", uneven).imle.inner_steps == 7  # cfm selects nothing
    with pytest.raises(ConfigError, match="must divide by 2"):  # the U-Net's rule still holds for every family
        family_config("cfm", "cfm-maze2d-umaze", ["task.horizon=102"])


def test_resumable_boundaries_and_split_sizes() -> None:
    config = resolve_preset("maze2d-umaze", ["imle.inner_steps=10", "train.accumulate=2"])
    assert family_spec("imle").resumable_step_multiple(config) == selection_boundary(config) == 5
    assert family_spec("diffusion").resumable_step_multiple(config) == 1
    assert family_spec("imle").split_keys == ("train.batch_size", "imle.select_size")
    for spec in FAMILIES.values():
        for key in spec.split_keys:
            section, _, name = key.partition(".")
            assert isinstance(getattr(getattr(config, section), name), int)


@pytest.mark.parametrize("horizon", [20, 40, 80])
@pytest.mark.parametrize(("family", "baseline"), [("diffusion", "cobl"), ("cfm", "cfm")])
def test_nav_presets_name_the_familys_own_preset(family: str, baseline: str, horizon: int) -> None:
    plain, own = f"nav-h{horizon}", f"{baseline}-nav-h{horizon}"
    assert family_config(family, plain) == resolve_preset(own)
    assert family_config(family, own) == resolve_preset(own)  # the full name works too
    overridden = family_config(family, plain, ["train.steps=7"])
    assert overridden.train.steps == 7 and overridden.task.name == plain
    family_spec(family).check_navigation(family_config(family, plain), "windows")  # FiLM, no inpainting
    with pytest.raises(ConfigError, match=f"inpaint false .*{own}"):
        family_spec(family).check_navigation(resolve_preset(plain), "windows")


def test_other_preset_names_are_unchanged() -> None:
    assert family_config("imle", "nav-h20") == resolve_preset("nav-h20")
    assert family_config("diffusion", "maze2d-umaze") == resolve_preset("maze2d-umaze")  # trains as before
    assert family_config("value", "diffuser-loco-hopper") == resolve_preset("diffuser-loco-hopper")
    medium = family_config("cfm", "maze2d-medium")  # no cfm preset of that name: the plain one
    assert medium == resolve_preset("maze2d-medium") and medium.flow.inpaint


def test_navigation_families() -> None:
    assert [name for name, spec in FAMILIES.items() if spec.navigation] == ["imle", "diffusion", "cfm"]
    family_spec("imle").check_navigation(resolve_preset("nav-h20"), "windows")
    with pytest.raises(ConfigError, match="windows: navigation windows train the imle, diffusion, cfm families"):
        family_spec("value").check_navigation(resolve_preset("nav-h20"), "windows")


def test_planner_aliases() -> None:
    assert dict(PLANNER_ALIASES) == {"cfm-nav": "cfm"}
    assert canonical_planner("cfm-nav") == "cfm" and canonical_planner("cfm") == "cfm"
    assert canonical_planner("imle-mppi") == "imle-mppi"
