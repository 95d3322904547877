"""The paper's code's training recipe, one difference at a time: selection per mini-batch, gradient
accumulation, the EMA's start and interval, the learning-rate schedule and the first-action loss weight."""

from dataclasses import replace

import pytest
import torch
from conftest import tiny_config

from imlectl.config import TrainConfig, resolve_preset
from imlectl.errors import ConfigError
from imlectl.families import family_spec
from imlectl.models.imle import IMLEGenerator
from imlectl.training.data import WindowTensors
from imlectl.training.diffusion_objective import weighted_regression_loss
from imlectl.training.imle_objective import CIMLEObjective
from imlectl.training.loop import LoopCallbacks, learning_rate, run_loop, update_ema
from imlectl.training.loss_weights import loss_element_weights


def _windows(count: int = 40, horizon: int = 8, obs: int = 2, act: int = 1) -> WindowTensors:
    rows = torch.randn(count + horizon, obs + act, generator=torch.Generator().manual_seed(1))
    return WindowTensors(rows=rows, starts=torch.arange(count), weights=None, horizon=horizon, observation_dim=obs)


def test_the_imle_presets_default_to_the_papers_code() -> None:
    for name in ("maze2d-umaze", "maze2d-medium", "maze2d-large", "loco-hopper", "loco-walker2d", "nav-h20"):
        config = resolve_preset(name)
        assert config.imle.inner_steps == 1 and config.imle.select_size == config.train.batch_size, name
        assert (config.train.accumulate, config.train.ema_every, config.train.ema_start) == (2, 10, 2000), name
        assert config.train.grad_clip == 0, name
    umaze, hopper = resolve_preset("maze2d-umaze"), resolve_preset("loco-hopper")
    assert umaze.imle.latent_noise == 1e-3 and umaze.train.lr_schedule == "constant" and umaze.train.warmup_steps == 0
    assert hopper.imle.latent_noise == 1e-4 and hopper.imle.action_weight == 10
    assert hopper.train.lr_schedule == "linear" and hopper.train.warmup_steps == 10_000


def test_linear_schedule_warms_up_then_falls_to_zero_at_the_last_step() -> None:
    config = TrainConfig(steps=100, lr=1.0, warmup_steps=10, lr_schedule="linear")
    assert learning_rate(0, config) == pytest.approx(0.1)
    assert learning_rate(9, config) == pytest.approx(1.0)
    assert learning_rate(10, config) == pytest.approx(1.0)
    assert learning_rate(55, config) == pytest.approx(0.5)
    assert learning_rate(100, config) == 0.0
    assert learning_rate(55, replace(config, lr_schedule="constant")) == 1.0


def test_ema_is_a_copy_until_its_start_then_moves_every_interval() -> None:
    config = TrainConfig(ema_decay=0.5, ema_every=10, ema_start=20)
    ema, weights = [torch.zeros(2)], [torch.ones(2)]
    update_ema(ema, weights, 10, config)
    assert ema[0].tolist() == [1.0, 1.0]  # step 10 <= ema_start: copied
    weights[0].fill_(3.0)
    update_ema(ema, weights, 25, config)  # not a multiple of ema_every: untouched
    assert ema[0].tolist() == [1.0, 1.0]
    update_ema(ema, weights, 30, config)  # 1 + 0.5 * (3 - 1)
    assert ema[0].tolist() == [2.0, 2.0]


class _CountingObjective(CIMLEObjective):
    """The cIMLE objective, counting its selections and the mini-batches it is asked for."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.selections, self.batches = 0, []

    def _select(self, generator: torch.Generator, autocast: bool) -> None:
        self.selections += 1
        super()._select(generator, autocast)

    def loss(self, batch: int, generator: torch.Generator, autocast: bool = False):
        self.batches.append(batch)
        return super().loss(batch, generator, autocast)


@pytest.mark.parametrize(("inner_steps", "selections"), [(1, 12), (3, 4)])
def test_selection_runs_every_inner_steps_mini_batches_and_steps_accumulate(inner_steps: int, selections: int) -> None:
    config = tiny_config(
        f"imle.inner_steps={inner_steps}", "imle.select_size=8", "train.accumulate=2", "train.checkpoint_every=6"
    )
    data = _windows()
    model = IMLEGenerator(config.model, 8, 3, 4)
    objective = _CountingObjective(model, data, config.imle, batch_size=8)
    train = replace(config.train, steps=6)
    state = run_loop(model, objective, train, torch.Generator().manual_seed(0), LoopCallbacks(lambda s: None))
    assert state.step == 6 and objective.batches == list(range(12))  # 2 mini-batches per optimizer step
    assert objective.selections == selections  # 64 fresh windows per step with inner_steps 1 at the presets' size


def test_first_action_weight_scales_only_the_first_steps_action_columns() -> None:
    weights = loss_element_weights(_windows(obs=2, act=1), 10.0, "imle.action_weight")
    assert weights.shape == (8, 3) and weights[0].tolist() == [1.0, 1.0, 10.0] and weights[1:].eq(1).all()
    assert loss_element_weights(_windows(), 1.0, "imle.action_weight") is None


def test_first_action_weight_changes_the_loss_by_the_first_actions_error() -> None:
    config = tiny_config("imle.select_size=8")
    data = _windows()
    model = IMLEGenerator(config.model, 8, 3, 4)
    plain = CIMLEObjective(model, data, config.imle, 8).loss(0, torch.Generator().manual_seed(0))[0]
    heavy_config = replace(config.imle, action_weight=3.0)
    heavy = CIMLEObjective(model, data, heavy_config, 8).loss(0, torch.Generator().manual_seed(0))[0]
    assert heavy > plain  # the same latents and batch (same seed); 2 extra copies of the first action's error


def test_diffusion_loss_weighs_the_first_action_by_hand() -> None:
    # two windows (H 4, D 3: 2 observation columns, 1 action); the only error is 0.5 on window 0's first action
    target = torch.zeros(2, 4, 3)
    pred = target.clone()
    pred[0, 0, 2] = 0.5
    weights = torch.tensor([2.0, 1.0])
    element = loss_element_weights(_windows(horizon=4, obs=2, act=1), 10.0, "diffusion.action_weight")
    # mean_i w_i mean_{h,d} m err: window 0 gives 2 * (10 * 0.25) / 12, window 1 gives 0
    expected = (2.0 * 10 * 0.25 / 12) / 2
    assert weighted_regression_loss(pred, target, weights, None, "l2", element).item() == pytest.approx(expected)
    assert weighted_regression_loss(pred, target, weights, None, "l2").item() == pytest.approx(expected / 10)
    assert weighted_regression_loss(pred, target, weights, None, "l1", element).item() == pytest.approx(expected * 2)


def test_diffuser_presets_weigh_the_first_action_as_diffuser() -> None:
    for env in ("hopper", "walker2d", "halfcheetah"):
        assert resolve_preset(f"diffuser-loco-{env}").diffusion.action_weight == 10
    for maze in ("umaze", "medium", "large"):
        assert resolve_preset(f"diffuser-maze2d-{maze}").diffusion.action_weight == 1
    with pytest.raises(ConfigError, match="diffusion.action_weight must be > 0"):
        resolve_preset("diffuser-loco-hopper", ["diffusion.action_weight=-1"])


def test_recipe_keys_are_validated() -> None:
    with pytest.raises(ConfigError, match="train.lr_schedule must be one of"):
        tiny_config("train.lr_schedule=cosine")
    with pytest.raises(ConfigError, match="train.accumulate must be > 0"):
        tiny_config("train.accumulate=0")
    with pytest.raises(ConfigError, match="imle.action_weight must be > 0"):
        tiny_config("imle.action_weight=0")
    uneven = tiny_config("imle.inner_steps=3", "train.accumulate=1", "train.checkpoint_every=10")  # RunConfig takes it
    with pytest.raises(ConfigError, match="train.checkpoint_every \\* train.accumulate must be a multiple"):
        family_spec("imle").validate(uneven)  # the imle family's rule
