"""Augmentation and labels on hand-made ETH/UCY-style windows (no trajdata needed)."""

from __future__ import annotations

import numpy as np
import pytest

from imlectl.datasets.eth_ucy.augment import augment_windows, rigid_transform, smooth_ego
from imlectl.datasets.eth_ucy.config import PrepareConfig, build_config
from imlectl.datasets.eth_ucy.extract import Windows
from imlectl.datasets.eth_ucy.labels import ego_controls, label_windows, neighbour_prediction
from imlectl.errors import ConfigError

DT, PAST, H, M = 0.4, 8, 20, 3


def _walk(start: np.ndarray, velocity: np.ndarray, first: int, count: int) -> np.ndarray:
    """(count, 4) states of a straight walk, the first at step `first`."""
    steps = np.arange(first, first + count)[:, None]
    return np.concatenate([start + DT * steps * velocity, np.broadcast_to(velocity, (count, 2))], -1)


def _scene(rng: np.random.Generator | None = None, n: int = 4) -> Windows:
    """n windows: an ego and M neighbours walking straight (the last neighbour leaves after 5 steps)."""
    rng = rng or np.random.default_rng(0)
    ego_h, ego_f, nb_h, nb_f = [], [], [], []
    for _ in range(n):
        p0, v0 = rng.uniform(-5, 5, 2), rng.uniform(-1.5, 1.5, 2)
        ego = _walk(p0, v0, -PAST, PAST + 1 + H)
        ego_h.append(ego[: PAST + 1])
        ego_f.append(ego[PAST + 1 :])
        walks = [_walk(rng.uniform(-5, 5, 2), rng.uniform(-1.5, 1.5, 2), -PAST, PAST + 1 + H) for _ in range(M)]
        nb_h.append([w[: PAST + 1] for w in walks])
        nb_f.append([w[PAST + 1 :] for w in walks])
    future_mask = np.ones((n, M, H), dtype=bool)
    future_mask[:, -1, 5:] = False
    nb_future = np.where(future_mask[..., None], np.array(nb_f), 0.0)
    return Windows(
        ego_history=np.array(ego_h),
        ego_future=np.array(ego_f),
        neighbour_history=np.array(nb_h),
        neighbour_history_mask=np.ones((n, M, PAST + 1), dtype=bool),
        neighbour_future=nb_future,
        neighbour_future_mask=future_mask,
        neighbour_mask=np.ones((n, M), dtype=bool),
        scene_set=np.array(["eth"] * n),
        scene=np.array(["biwi_eth"] * n),
        agent_id=np.array([str(i) for i in range(n)]),
        time_step=np.arange(n, dtype=np.int64),
    )


def _all_positions(w: Windows) -> np.ndarray:
    """(n, 1 + M, T, 2) positions of ego and neighbours over history and future."""
    ego = np.concatenate([w.ego_history, w.ego_future], 1)[:, None, :, :2]
    nb = np.concatenate([w.neighbour_history, w.neighbour_future], 2)[..., :2]
    return np.concatenate([ego, nb], 1)


def test_rotation_keeps_pairwise_distances_and_speeds() -> None:
    scene = _scene()
    angles = np.array([0.3, 1.7, np.pi, 5.9])
    rotated = rigid_transform(scene, angles, np.zeros((4, 2)))
    before, after = _all_positions(scene), _all_positions(rotated)
    mask = np.concatenate(
        [
            np.ones((4, 1, PAST + 1 + H), bool),
            np.concatenate([scene.neighbour_history_mask, scene.neighbour_future_mask], 2),
        ],
        1,
    )
    for a, b in ((0, 1), (0, 3), (1, 2)):
        both = mask[:, a] & mask[:, b]
        d_before = np.linalg.norm(before[:, a] - before[:, b], axis=-1)
        d_after = np.linalg.norm(after[:, a] - after[:, b], axis=-1)
        np.testing.assert_allclose(d_after[both], d_before[both], atol=1e-9)
    assert not np.allclose(after, before)
    np.testing.assert_allclose(rotated.ego_history[:, -1, :2], scene.ego_history[:, -1, :2])  # about the ego
    np.testing.assert_allclose(
        np.linalg.norm(rotated.neighbour_history[..., 2:], axis=-1),
        np.linalg.norm(scene.neighbour_history[..., 2:], axis=-1),
    )
    assert (rotated.neighbour_future[~scene.neighbour_future_mask] == 0).all()  # padding stays zero


def test_translation_keeps_velocities_and_controls() -> None:
    scene = _scene()
    shift = np.array([[1.0, -2.0], [0.5, 0.5], [-3.0, 0.0], [4.0, 4.0]])
    moved = rigid_transform(scene, np.zeros(4), shift)
    np.testing.assert_allclose(moved.ego_history[..., 2:], scene.ego_history[..., 2:])
    np.testing.assert_allclose(moved.neighbour_future[..., 2:], scene.neighbour_future[..., 2:])
    np.testing.assert_allclose(ego_controls(moved, DT)[1], ego_controls(scene, DT)[1], atol=1e-12)
    np.testing.assert_allclose(moved.ego_future[..., :2], scene.ego_future[..., :2] + shift[:, None])


def test_smoothing_keeps_a_straight_path_and_reduces_jitter() -> None:
    scene = _scene()
    straight = smooth_ego(scene, np.ones(4, dtype=bool), 7, 2, DT)
    np.testing.assert_allclose(straight.ego_future, scene.ego_future, atol=1e-9)
    rng = np.random.default_rng(3)
    noisy = Windows(
        **(
            vars(scene)
            | {"ego_future": scene.ego_future + np.pad(rng.normal(0, 0.1, (4, H, 2)), ((0, 0), (0, 0), (0, 2)))}
        )
    )
    which = np.array([True, False, True, False])
    smoothed = smooth_ego(noisy, which, 7, 2, DT)

    def rough(w: Windows) -> np.ndarray:
        return np.abs(np.diff(w.ego_future[..., :2], 2, axis=1)).sum((1, 2))

    assert (rough(smoothed)[which] < 0.5 * rough(noisy)[which]).all()
    np.testing.assert_array_equal(smoothed.ego_future[~which], noisy.ego_future[~which])
    positions, controls = ego_controls(smoothed, DT)
    # velocities are the backward differences of the smoothed positions
    np.testing.assert_allclose(smoothed.ego_future[which, :, 2:], controls[which], atol=1e-9)


def test_augmentation_is_seeded_and_records_its_transforms() -> None:
    scene = _scene()
    config = PrepareConfig(augment=3, smooth_prob=0.5)
    first, transforms = augment_windows(scene, config, np.random.default_rng(7))
    again, _ = augment_windows(scene, config, np.random.default_rng(7))
    np.testing.assert_array_equal(first.ego_future, again.ego_future)
    assert len(first) == 16
    np.testing.assert_array_equal(transforms.source, np.repeat(np.arange(4), 4))
    names = transforms.names()
    assert names[0] == "none" and all(
        n.startswith("rotate+translate") for n, c in zip(names, transforms.copy, strict=True) if c
    )
    np.testing.assert_array_equal(first.ego_future[transforms.copy == 0], scene.ego_future)


def test_labels_on_a_straight_scene() -> None:
    scene = _scene()
    config = PrepareConfig()
    steps, columns = label_windows(scene, config)
    positions, controls = ego_controls(scene, DT)
    np.testing.assert_allclose(positions[:, :1] + DT * np.cumsum(controls, 1), positions[:, 1:], atol=1e-12)
    # straight walkers: the constant-velocity prediction is the ground truth wherever it is known
    known = scene.neighbour_future_mask
    np.testing.assert_allclose(
        neighbour_prediction(scene, H, DT)[known], scene.neighbour_future[..., :2][known], atol=1e-9
    )
    np.testing.assert_allclose(steps["barrier_cv"][known], steps["barrier_gt"][known], atol=1e-9)
    assert np.isnan(steps["barrier_gt"][~known]).all() and not np.isnan(steps["barrier_cv"]).any()
    # the barrier is negative exactly where the clearance is under the safety radius
    d = np.linalg.norm(positions[:, None, 1:] - scene.neighbour_future[..., :2], axis=-1)
    np.testing.assert_array_equal((steps["barrier_gt"] < 0)[known], (d < 1.0)[known])
    np.testing.assert_allclose(columns["min_clearance_gt_m"], np.where(known, d, np.inf).min((1, 2)))
    for r in (0.5, 0.7, 1.0):
        np.testing.assert_array_equal(
            columns[f"collision_{r:.1f}".replace(".", "p") + "m"], columns["min_clearance_gt_m"] < r
        )
    assert (columns["safety_return"] <= 0).all() and (columns["clf_return"] <= 0).all()


def test_two_walkers_on_a_collision_course() -> None:
    scene = _scene(n=1)
    # ego walks +x along y = 0 through the origin at step 10; neighbour 0 walks -x towards it
    ego = _walk(np.array([-10 * DT, 0.0]), np.array([1.0, 0.0]), -PAST, PAST + 1 + H)
    other = _walk(np.array([10 * DT, 0.0]), np.array([-1.0, 0.0]), -PAST, PAST + 1 + H)
    far = _walk(np.array([0.0, 50.0]), np.array([0.0, 0.0]), -PAST, PAST + 1 + H)
    nb = np.stack([other, far, far])
    scene = Windows(
        **(
            vars(scene)
            | {
                "ego_history": ego[None, : PAST + 1],
                "ego_future": ego[None, PAST + 1 :],
                "neighbour_history": nb[None, :, : PAST + 1],
                "neighbour_future": nb[None, :, PAST + 1 :],
                "neighbour_future_mask": np.ones((1, M, H), dtype=bool),
            }
        )
    )
    steps, columns = label_windows(scene, PrepareConfig())
    assert columns["min_clearance_gt_m"][0] == pytest.approx(0.0, abs=1e-9)
    assert columns["collision_0p5m"][0] and columns["safety_return"][0] < 0
    assert steps["barrier_gt"][0, 0, 9] == pytest.approx(-1.0)  # step 10 (index 9): both at the origin
    assert (steps["cbf_residual_gt"][0, 1:] > 0).all()  # the far, standing neighbour never violates


def test_presets_and_config_errors() -> None:
    assert build_config("nav-h40").horizon == 40 and build_config("nav-h40").dt_s == 0.2
    assert build_config("nav-h80").history == 32
    custom = build_config("nav-h20", dt_s=0.2)
    assert custom.history == 16 and custom.smooth_window == 13
    with pytest.raises(ConfigError, match="unknown scene"):
        PrepareConfig(train_scenes=("eth", "atlantis"))
    with pytest.raises(ConfigError, match="both"):
        PrepareConfig(train_scenes=("eth",), test_scenes=("eth",))
    with pytest.raises(ConfigError, match="`dt_s` must divide or be a multiple of"):
        PrepareConfig(dt_s=0.3)
    with pytest.raises(ConfigError, match="`preset`: unknown preset 'nav-h30'"):
        build_config("nav-h30")
