import pytest

from imlectl.config import RunConfig, preset_names, resolve_preset
from imlectl.errors import ConfigError


def test_presets_mirror_the_paper_appendix() -> None:
    assert {"maze2d-umaze", "maze2d-medium", "maze2d-large"} <= set(preset_names())
    umaze = resolve_preset("maze2d-umaze")
    assert umaze.model.latent_dim == 3 and umaze.model.dim_mults == (1, 2, 4, 8)
    assert umaze.imle.num_candidates == 10 and umaze.train.lr == 1e-4 and umaze.train.batch_size == 32
    assert umaze.train.steps == 100_000
    assert [resolve_preset(f"maze2d-{m}").task.horizon for m in ("umaze", "medium", "large")] == [128, 256, 384]


def test_overrides_and_round_trip() -> None:
    config = resolve_preset("maze2d-umaze", ["train.lr=3e-4", "train.precision=bf16", "model.dim_mults=[1, 4]"])
    assert config.train.lr == 3e-4 and config.train.precision == "bf16" and config.model.dim_mults == (1, 4)
    assert RunConfig.from_dict(config.as_dict()) == config


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.foo=1", "unknown key 'train.foo'; valid keys: train.steps"),
        ("train.steps=0", "train.steps must be > 0, got 0"),
        ("train.lr=-1", "train.lr must be > 0"),
        ("nonsense", "expected section.key=value"),
        ("task.horizon=100", "must divide by 2^3"),
        ("train.batch_size=x", "train.batch_size must be int"),
    ],
)
def test_bad_overrides_are_one_line_errors(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("^", r"\^")):
        resolve_preset("maze2d-umaze", [override])


def test_unknown_preset_lists_known_ones() -> None:
    with pytest.raises(ConfigError, match="known presets: .*maze2d-umaze"):
        resolve_preset("maze2d-huge")
