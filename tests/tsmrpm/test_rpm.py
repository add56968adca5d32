import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tsmrpm import RPMConfig, tps_rpm


def rope(points: int = 21, length: float = 0.4, bend: float = 1.5) -> np.ndarray:
    """A smoothly bent planar rope (metres), ordered from its root."""
    arc = np.linspace(0.0, length, points)
    heading = bend * arc / length
    steps = np.column_stack([np.cos(heading), np.sin(heading)]) * (length / (points - 1))
    return np.vstack([[0.0, 0.0], np.cumsum(steps[:-1], axis=0)])


def rotation_2d(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def test_recovers_a_known_permutation_under_a_rigid_motion_and_a_small_bend():
    source = rope()
    moved = source @ rotation_2d(0.4).T + [0.05, -0.03]
    moved[:, 1] += 0.3 * (moved[:, 0] - moved[0, 0]) ** 2  # a small bend
    permutation = np.random.default_rng(0).permutation(len(source))
    target = moved[permutation]

    registration = tps_rpm(source, target)

    # Source point i is target point inverse[i].
    inverse = np.argsort(permutation)
    np.testing.assert_array_equal(registration.correspondence.argmax(axis=1), inverse)
    np.testing.assert_allclose(registration.transform(source), moved, atol=2e-3)
    assert registration.n_iter == RPMConfig().n_steps
    assert np.isfinite(registration.objective)


def test_outliers_in_the_target_go_to_the_outlier_column():
    source = rope()
    clutter = np.array([[0.6, 0.6], [-0.5, 0.4], [0.5, -0.6], [-0.6, -0.5]])
    target = np.vstack([source + [0.02, 0.01], clutter])

    registration = tps_rpm(source, target)

    column_mass = registration.correspondence.sum(axis=0)
    assert np.all(column_mass[len(source) :] < 1e-3)
    np.testing.assert_array_equal(
        registration.correspondence.argmax(axis=1), np.arange(len(source))
    )


def test_clouds_of_different_sizes_register():
    source = rope(points=21)
    target = rope(points=31) + [0.03, 0.02]

    registration = tps_rpm(source, target)

    assert registration.correspondence.shape == (21, 31)
    best = registration.correspondence.argmax(axis=1)
    assert best[0] <= 1 and best[-1] >= 29 and np.all(np.diff(best) >= 0)
    np.testing.assert_allclose(registration.transform(source[[0, -1]]), target[[0, -1]], atol=5e-3)


def test_registers_3d_ropes():
    planar = rope()
    source = np.column_stack([planar, 0.1 * planar[:, 0] ** 2])
    target = (
        source
        @ np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]]).T
    )
    target = target + [0.02, 0.0, 0.05]

    registration = tps_rpm(source, target)

    np.testing.assert_array_equal(registration.correspondence.argmax(axis=1), np.arange(21))
    np.testing.assert_allclose(registration.transform(source), target, atol=2e-3)


def test_a_straight_rope_registers_without_nan():
    straight = np.column_stack([np.linspace(0, 0.4, 21), np.zeros(21)])

    registration = tps_rpm(straight, straight + [0.05, 0.02])

    assert np.all(np.isfinite(registration.correspondence))
    np.testing.assert_allclose(registration.transform(straight), straight + [0.05, 0.02], atol=2e-3)


def test_normalized_schedule_is_invariant_to_a_1e3_scale_and_a_1e6_shift():
    source = rope()
    target = source @ rotation_2d(0.3).T + [0.04, 0.02]
    config = RPMConfig(normalize=True, rotation_starts=2)
    scale, shift = 1e3, 1e6

    metres = tps_rpm(source, target, config)
    millimetres = tps_rpm(scale * source + shift, scale * target + shift, config)

    np.testing.assert_allclose(millimetres.correspondence, metres.correspondence, atol=1e-6)
    queries = source + 0.01
    np.testing.assert_allclose(
        (millimetres.transform(scale * queries + shift) - shift) / scale,
        metres.transform(queries),
        atol=1e-8,
    )
    assert millimetres.objective == pytest.approx(metres.objective * scale**2, rel=1e-5)


def test_normalized_schedule_matches_the_metric_one_on_a_rope_of_the_reference_radius():
    source = rope()
    radius = np.sqrt(np.mean(np.sum((source - source.mean(axis=0)) ** 2, axis=1)))
    target = source + [0.03, 0.01]

    metric = tps_rpm(source, target, RPMConfig(rotation_starts=1))
    normalized = tps_rpm(
        source, target, RPMConfig(rotation_starts=1, normalize=True, normalized_radius=radius)
    )

    np.testing.assert_allclose(normalized.correspondence, metric.correspondence, atol=1e-9)


def test_clouds_in_millimetres_warn_under_the_metric_schedule():
    source = 1e3 * rope()

    with pytest.warns(UserWarning, match="normalize=True"):
        tps_rpm(source, source + 5.0, RPMConfig(rotation_starts=1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tps_rpm(source, source + 5.0, RPMConfig(rotation_starts=1, normalize=True))


@settings(max_examples=10)
@given(seed=st.integers(0, 2**32 - 1))
def test_permuting_the_target_permutes_the_correspondence(seed):
    rng = np.random.default_rng(seed)
    source = rope(bend=rng.uniform(0.5, 2.5))
    target = source @ rotation_2d(rng.uniform(-0.5, 0.5)).T + rng.uniform(-0.1, 0.1, 2)
    permutation = rng.permutation(len(target))
    config = RPMConfig(rotation_starts=1)

    plain = tps_rpm(source, target, config)
    permuted = tps_rpm(source, target[permutation], config)

    np.testing.assert_allclose(
        permuted.correspondence, plain.correspondence[:, permutation], atol=1e-8
    )


def test_fixed_pairs_hold_their_rows_and_columns():
    source = rope()
    target = source[::-1] + [0.01, 0.0]  # reversed order: root is the last target point

    registration = tps_rpm(source, target, fixed_pairs=[(0, 20)])

    assert registration.correspondence[0, 20] == pytest.approx(1.0)
    assert registration.correspondence[0].sum() == pytest.approx(1.0)
    assert registration.correspondence[:, 20].sum() == pytest.approx(1.0)


def test_correspondence_rows_and_columns_sum_to_at_most_one():
    source = rope()
    registration = tps_rpm(source, rope(points=15, bend=2.0) + 0.02)

    assert np.all(registration.correspondence >= 0)
    assert np.all(registration.correspondence.sum(axis=1) <= 1 + 1e-2)
    assert np.all(registration.correspondence.sum(axis=0) <= 1 + 1e-2)
