"""Reward weights: exponential (median / MAD), linear and none."""

from __future__ import annotations

import numpy as np
import pytest

from imlectl.control.reward_weights import WeightConfig, compute_weights, exponential_weights, linear_weights
from imlectl.errors import ConfigError, DataError


def test_exponential_weights_equal_one_at_the_median_and_grow_with_the_return() -> None:
    returns = np.array([-7.0, -3.0, -1.0, 0.0, 2.0, 5.0, 11.0])
    weights, median, scale, spread = exponential_weights(returns, beta=2.0)
    assert median == 0.0 and spread == "mad"
    assert weights[returns == median] == pytest.approx(1.0)
    assert scale == pytest.approx(2.0 * 3.0)  # MAD of |r - 0| = median of (7, 3, 1, 0, 2, 5, 11)
    assert np.all(np.diff(weights) > 0)
    np.testing.assert_allclose(weights, np.exp(returns / 6.0))


def test_default_exponential_weights_are_clipped() -> None:
    returns = np.concatenate([np.linspace(-1.0, 1.0, 99), [-50.0, 50.0]])  # median 0, MAD about 0.5
    result = compute_weights(returns, WeightConfig())
    assert result.weights[-2] == 0.1 and result.weights[-1] == 3.0
    assert result.weights[49] == pytest.approx(1.0)


def test_zero_mad_falls_back_to_the_mean_absolute_deviation() -> None:
    returns = np.array([0.0, 0.0, 0.0, -4.0, -8.0])  # more than half equal: MAD = 0
    result = compute_weights(returns, WeightConfig(clip=None))
    assert result.spread == "mean-abs-dev" and result.scale == pytest.approx(12.0 / 5)
    assert result.weights[0] == 1.0 and result.weights[-1] < result.weights[-2] < 1.0
    flat = compute_weights(np.full(4, 3.0), WeightConfig())
    np.testing.assert_array_equal(flat.weights, np.ones(4))


def test_linear_and_none() -> None:
    returns = np.array([2.0, 4.0, 10.0])
    np.testing.assert_allclose(linear_weights(returns), [0.0, 0.25, 1.0])
    none = compute_weights(returns, WeightConfig(scheme="none", clip=None))
    np.testing.assert_array_equal(none.weights, np.ones(3))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"scheme": "softmax"}, "`scheme`"), ({"beta": 0.0}, "`beta`"), ({"clip": (2.0, 1.0)}, "`clip`")],
)
def test_bad_config(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        WeightConfig(**kwargs)


def test_bad_returns() -> None:
    with pytest.raises(DataError, match="not finite"):
        compute_weights(np.array([1.0, np.nan]), WeightConfig())
    with pytest.raises(DataError, match="non-empty"):
        compute_weights(np.array([]), WeightConfig())
