"""TSM-RPM with the rope's known length: Theorem 1 whatever the camera sees."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.tsmrpm.ropes import l_rope, random_curve, rotation_2d, straightening_demo
from tsmrpm import resample_curve, tps_rpm, tsm_transfer

VARIANTS = ["cartesian", "tangent"]
FIELDS = ("positions", "shapes", "tangents", "rotations", "alignment")


def curve_length(curve):
    return np.linalg.norm(np.diff(curve, axis=-2), axis=-1).sum(axis=-1)


def observe(rng, curve, noise_m, drop_fraction):
    """The curve seen with Gaussian noise and dropped points; the root is always seen."""
    noisy = curve + rng.normal(0.0, noise_m, curve.shape)
    kept = (rng.random(len(curve)) >= drop_fraction) | (np.arange(len(curve)) == 0)
    return noisy[kept]


@settings(max_examples=10)
@given(
    seed=st.integers(0, 2**32 - 1),
    variant=st.sampled_from(VARIANTS + ["cartesian-3d"]),
    noise_m=st.sampled_from([0.0, 0.002, 0.005]),
    drop_fraction=st.sampled_from([0.0, 0.2]),
)
def test_theorem_1_every_planned_shape_has_the_known_length(seed, variant, noise_m, drop_fraction):
    rng = np.random.default_rng(seed)
    dim = 3 if variant.endswith("3d") else 2
    variant = variant.removesuffix("-3d")
    train_frames = np.stack([random_curve(rng, 15, dim) for _ in range(4)])
    rope = random_curve(rng, int(rng.integers(8, 20)), dim)
    rope_length, rope_nodes = curve_length(rope), int(rng.integers(5, 25))
    test = observe(rng, rope, noise_m, drop_fraction) + rng.uniform(-0.1, 0.1, dim)
    grasp = int(rng.integers(1, 15))

    result = tsm_transfer(
        train_frames, test, grasp, variant=variant, rope_length=rope_length, rope_nodes=rope_nodes
    )

    assert result.shapes.shape == (4, rope_nodes, dim)
    np.testing.assert_allclose(curve_length(result.shapes), rope_length, rtol=1e-9, atol=0)
    np.testing.assert_allclose(np.linalg.norm(result.tangents, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(result.shapes[:, 0], np.broadcast_to(test[0], (4, dim)))
    np.testing.assert_array_equal(result.positions, result.shapes[:, result.grasp_index])
    # The grasped node never leaves its arc length on the rope, nor any node the rope's length.
    reach = result.grasp_index * rope_length / (rope_nodes - 1)
    assert np.all(np.linalg.norm(result.positions - test[0], axis=1) <= reach * (1 + 1e-12))
    assert np.all(np.linalg.norm(result.shapes - test[0], axis=-1) <= rope_length * (1 + 1e-12))


@pytest.mark.parametrize("variant", VARIANTS)
def test_exact_observations_give_bit_for_bit_the_papers_result(variant):
    # The benchmark's grid ropes: 21 nodes, 2 cm apart, the corner on a node.
    demo = straightening_demo()
    states = [
        {"first_side": first, "corner_deg": corner, "heading_deg": heading, "root": root}
        for first, corner, heading, root in [
            (0.10, 45.0, -45.0, (-0.2, -0.2)),
            (0.18, 90.0, 0.0, (0.0, 0.0)),
            (0.26, 120.0, 30.0, (0.2, 0.1)),
            (0.30, 135.0, 45.0, (0.2, 0.2)),
        ]
    ]
    for state in states:
        test = l_rope(**state)
        paper = tsm_transfer(demo, test, 20, variant=variant)
        known = tsm_transfer(demo, test, 20, variant=variant, rope_length=0.4)

        assert known.grasp_index == paper.grasp_index
        for field in FIELDS:
            assert np.array_equal(getattr(known, field), getattr(paper, field)), (state, field)


def test_a_shared_registration_is_kept_on_exact_observations_and_redone_on_noisy_ones():
    demo, test = straightening_demo(), l_rope(0.14, 60.0)
    noisy = test + np.random.default_rng(0).normal(0.0, 0.005, test.shape)

    exact = tsm_transfer(demo, test, 20, registration=(shared := tps_rpm(demo[0], test)))
    seen = tsm_transfer(demo, noisy, 20, registration=tps_rpm(demo[0], noisy), rope_length=0.4)
    exact_known = tsm_transfer(demo, test, 20, registration=shared, rope_length=0.4)

    assert exact_known.registration is shared
    assert np.array_equal(exact_known.shapes, exact.shapes)
    redone = tsm_transfer(demo, resample_curve(noisy, 21), 20)
    assert seen.grasp_index == redone.grasp_index
    np.testing.assert_allclose(seen.tangents, redone.tangents, atol=1e-12)


@pytest.mark.parametrize("noise_m", [0.002, 0.005])
def test_noise_lengthens_the_papers_plans_but_not_the_known_length_ones(noise_m):
    demo, rope = straightening_demo(), l_rope(0.3, 135.0)
    noisy = rope + np.random.default_rng(1).normal(0.0, noise_m, rope.shape)

    paper = tsm_transfer(demo, noisy, 20)
    known = tsm_transfer(demo, noisy, 20, rope_length=0.4)

    assert np.all(curve_length(paper.shapes) > 0.4)
    np.testing.assert_allclose(curve_length(known.shapes), 0.4, rtol=1e-12)
    assert np.linalg.norm(known.positions - noisy[0], axis=1).max() <= 0.4 * (1 + 1e-12)


def test_points_dropped_from_a_straight_side_change_nothing():
    demo, rope = straightening_demo(), l_rope(0.2, 90.0)  # the corner is node 10

    exact = tsm_transfer(demo, rope, 20)
    sparse = tsm_transfer(demo, np.delete(rope, [3, 7, 14], axis=0), 20, rope_length=0.4)

    assert sparse.grasp_index == exact.grasp_index == 20
    np.testing.assert_allclose(sparse.shapes, exact.shapes, atol=1e-9)


def test_the_grasp_index_is_the_ropes_node_even_where_the_camera_missed_it():
    demo, rope = straightening_demo(), l_rope(0.2, 90.0)

    result = tsm_transfer(demo, rope[:-1], 20, rope_length=0.4)  # the free end unseen

    assert result.grasp_index == 20 and result.shapes.shape == (6, 21, 2)
    np.testing.assert_allclose(curve_length(result.shapes), 0.4, rtol=1e-12)


def test_rigidly_moved_noisy_rope_moves_the_known_length_plan_by_the_same_motion():
    demo = straightening_demo()
    noisy = l_rope(0.22, 100.0) + np.random.default_rng(2).normal(0.0, 0.003, (21, 2))
    rotation, shift = rotation_2d(0.7), np.array([0.1, -0.05])

    plain = tsm_transfer(demo, noisy, 20, rope_length=0.4)
    moved = tsm_transfer(demo, noisy @ rotation.T + shift, 20, rope_length=0.4)

    np.testing.assert_allclose(moved.positions, plain.positions @ rotation.T + shift, atol=1e-9)


def test_resample_curve_spaces_points_equally_along_the_polyline():
    curve = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])

    resampled = resample_curve(curve, 5)

    np.testing.assert_allclose(resampled, [[0, 0], [1, 0], [1, 1], [1, 2], [1, 3]], atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rope_length": 0.0}, "`rope_length` to be a finite number > 0"),
        ({"rope_length": -0.4}, "`rope_length` to be a finite number > 0"),
        ({"rope_length": np.nan}, "`rope_length` to be a finite number > 0"),
        ({"rope_length": np.inf}, "`rope_length` to be a finite number > 0"),
        ({"rope_length": "0.4"}, "`rope_length` to be a finite number > 0"),
        ({"rope_length": True}, "`rope_length` to be a finite number > 0"),
        ({"rope_nodes": 21}, "`rope_nodes` only with `rope_length`"),
        ({"rope_length": 0.4, "rope_nodes": 1}, "`rope_nodes` to be an integer >= 2"),
        ({"rope_length": 0.4, "rope_nodes": 21.0}, "`rope_nodes` to be an integer >= 2"),
        (
            {"rope_length": 0.4, "rope_nodes": 2, "variant": "tangent"},
            "`rope_nodes` to be an integer >= 3",
        ),
    ],
)
def test_bad_rope_arguments_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        tsm_transfer(straightening_demo(), l_rope(), 20, **kwargs)
