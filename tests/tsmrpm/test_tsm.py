import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.tsmrpm.ropes import (
    assert_proper_rotations,
    l_rope,
    random_curve,
    rotation_2d,
    straightening_demo,
)
from tsmrpm import stretch_check, tps_transfer, tsm_transfer

VARIANTS = ["cartesian", "tangent"]


def curve_length(curve):
    return np.linalg.norm(np.diff(curve, axis=-2), axis=-1).sum(axis=-1)


@settings(max_examples=8)
@given(seed=st.integers(0, 2**32 - 1), variant=st.sampled_from(VARIANTS))
def test_theorem_1_every_predicted_shape_keeps_the_test_length(seed, variant):
    rng = np.random.default_rng(seed)
    train_frames = np.stack([random_curve(rng, 15) for _ in range(4)])
    test = random_curve(rng, int(rng.integers(8, 20))) + rng.uniform(-0.1, 0.1, 2)
    grasp = int(rng.integers(1, 15))

    result = tsm_transfer(train_frames, test, grasp, variant=variant)

    np.testing.assert_allclose(curve_length(result.shapes), curve_length(test), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(result.tangents, axis=-1), 1.0, atol=1e-12)
    reach = curve_length(test[: result.grasp_index + 1])
    assert np.all(np.linalg.norm(result.positions - test[0], axis=1) <= reach + 1e-12)
    np.testing.assert_allclose(result.positions[0], test[result.grasp_index])
    np.testing.assert_allclose(result.shapes[0], test)


@pytest.mark.parametrize("variant", VARIANTS)
def test_identity_reproduces_the_training_grasp_trajectory(variant):
    demo = straightening_demo()

    result = tsm_transfer(demo, demo[0], grasp_index=20, variant=variant)

    assert result.grasp_index == 20
    np.testing.assert_allclose(result.positions, demo[:, 20], atol=1e-3)
    np.testing.assert_allclose(result.shapes, demo, atol=1e-3)


def test_rigidly_moved_test_rope_moves_both_methods_outputs_by_the_same_motion():
    demo = straightening_demo()
    test = l_rope(first_side=0.24, corner_deg=100.0)
    rotation, shift = rotation_2d(0.7), np.array([0.1, -0.05])
    moved = test @ rotation.T + shift
    yaw = np.stack([rotation_2d(a) for a in np.linspace(0, 0.5, len(demo))])

    tps_plain = tps_transfer(demo[0], test, demo[:, 20], yaw)
    tps_moved = tps_transfer(demo[0], moved, demo[:, 20], yaw)
    tsm_plain = tsm_transfer(demo, test, 20)
    tsm_moved = tsm_transfer(demo, moved, 20)

    np.testing.assert_allclose(
        tps_moved.positions, tps_plain.positions @ rotation.T + shift, atol=1e-3
    )
    np.testing.assert_allclose(tps_moved.rotations, rotation @ tps_plain.rotations, atol=1e-3)
    np.testing.assert_allclose(
        tsm_moved.positions, tsm_plain.positions @ rotation.T + shift, atol=1e-9
    )
    np.testing.assert_allclose(tsm_moved.rotations, rotation @ tsm_plain.rotations, atol=1e-9)
    assert tsm_moved.grasp_index == tsm_plain.grasp_index


def test_tangent_variant_is_equivariant_too():
    demo = straightening_demo()
    test = l_rope(first_side=0.24, corner_deg=100.0)
    rotation, shift = rotation_2d(-0.5), np.array([0.05, 0.1])

    plain = tsm_transfer(demo, test, 20, variant="tangent")
    moved = tsm_transfer(demo, test @ rotation.T + shift, 20, variant="tangent")

    np.testing.assert_allclose(moved.positions, plain.positions @ rotation.T + shift, atol=5e-3)


def test_rope_heading_along_minus_x_transfers_across_the_wrap():
    # Tangents at +-180 degrees: averaging angles would send them to 0 degrees.
    demo = straightening_demo(heading_deg=180.0)
    test = l_rope(heading_deg=183.0)  # the training L turned by 3 degrees
    turn = rotation_2d(np.radians(3.0))

    result = tsm_transfer(demo, test, 20)

    np.testing.assert_allclose(result.positions, demo[:, 20] @ turn.T, atol=1e-3)
    assert np.all(result.tangents[-1, :, 0] < -0.99)  # still heading along -x


def test_tps_rpm_overstretches_where_the_paper_says_and_tsm_rpm_does_not():
    # Fig. 1: straighten the equal-sided L; at test the first side is 30 cm.
    demo = straightening_demo()
    test = l_rope(first_side=0.30)

    tps = tps_transfer(demo[0], test, demo[:, 20])
    tsm = tsm_transfer(demo, test, 20)

    assert stretch_check(test[0], tps.positions, 0.4).overstretched
    tsm_check = stretch_check(test[0], tsm.positions, 0.4)
    assert not tsm_check.overstretched
    assert tsm_check.max_distance == pytest.approx(0.4, abs=1e-9)  # pulled straight, no more


def test_tsm_rotations_are_proper_and_follow_the_grasp_tangent():
    demo = straightening_demo()
    result = tsm_transfer(demo, l_rope(first_side=0.16, corner_deg=75.0), 20)

    rotations = result.rotations
    assert_proper_rotations(rotations)
    np.testing.assert_allclose(rotations[:, :, 0], result.tangents[:, 19], atol=1e-12)


def test_world_frame_copies_training_tangents_literally():
    demo = straightening_demo()
    test = l_rope(heading_deg=30.0, root=(0.1, 0.0))

    literal = tsm_transfer(demo, test, 20, frame="world")
    rooted = tsm_transfer(demo, test, 20, frame="root")

    np.testing.assert_allclose(literal.tangents[-1], np.tile([1.0, 0.0], (20, 1)), atol=1e-9)
    heading = np.radians(30.0)
    np.testing.assert_allclose(
        rooted.tangents[-1], np.tile([np.cos(heading), np.sin(heading)], (20, 1)), atol=1e-9
    )
    np.testing.assert_allclose(rooted.alignment, rotation_2d(heading), atol=1e-12)


def test_3d_ropes_transfer_with_the_best_fit_frame_equivariantly():
    rng = np.random.default_rng(3)
    base = random_curve(rng, 15, dim=3)
    demo = np.stack(
        [base + [0.0, 0.0, 0.01 * t] * np.linspace(0, 1, 15)[:, None] for t in range(4)]
    )
    angle = 0.4
    rotation = np.array(
        [[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]]
    )
    test = base + 0.002 * rng.normal(size=base.shape)

    plain = tsm_transfer(demo, test, 14, frame="best-fit")
    moved = tsm_transfer(demo, test @ rotation.T + 0.05, 14, frame="best-fit")

    np.testing.assert_allclose(curve_length(plain.shapes), curve_length(test), atol=1e-9)
    np.testing.assert_allclose(moved.positions, plain.positions @ rotation.T + 0.05, atol=1e-3)
    rotations = plain.rotations
    assert_proper_rotations(rotations, atol=1e-9)


def test_test_rope_with_more_nodes_than_training():
    demo = straightening_demo()
    test = l_rope(first_side=0.22, nodes=31)

    result = tsm_transfer(demo, test, 20)

    assert result.shapes.shape == (6, 31, 2)
    assert result.tangents.shape == (6, 30, 2)
    assert result.grasp_index >= 29


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"train_frames": np.zeros((6, 21))}, r"`train_frames` to have shape \(\*, \*, \*\)"),
        ({"train_frames": np.zeros((6, 21, 4))}, "`train_frames` to have shape"),
        ({"test_points": np.zeros((21, 3))}, r"`test_points` to have shape \(N, 2\)"),
        ({"test_points": np.zeros((1, 2))}, "`test_points` to have at least 2"),
        ({"grasp_index": 21}, r"`grasp_index` in \[0, 21\)"),
        ({"grasp_index": 2.0}, "`grasp_index` to be an integer"),
        ({"variant": "polar"}, "`variant`"),
        ({"frame": "local"}, "`frame`"),
        ({"test_points": np.zeros((21, 2))}, "`test_points` to have no zero-length segments"),
    ],
)
def test_bad_input_raises_value_error(kwargs, message):
    arguments = {
        "train_frames": straightening_demo(),
        "test_points": l_rope(),
        "grasp_index": 20,
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        tsm_transfer(**arguments)


def test_tangent_variant_refuses_3d_curves():
    rng = np.random.default_rng(0)
    curve = random_curve(rng, 10, dim=3)
    with pytest.raises(ValueError, match="planar"):
        tsm_transfer(curve[None], curve, 5, variant="tangent")


def test_a_shared_registration_gives_the_same_transfer_as_registering_again():
    demo, test = straightening_demo(), l_rope(0.12, 120.0)
    alone = tsm_transfer(demo, test, 20)
    registration = tps_transfer(demo[0], test, demo[:, 20]).registration

    shared = tsm_transfer(demo, test, 20, registration=registration)

    assert shared.registration is registration and shared.grasp_index == alone.grasp_index
    np.testing.assert_allclose(shared.shapes, alone.shapes, atol=1e-12)


def test_a_registration_of_other_clouds_is_refused():
    demo = straightening_demo()
    other = tps_transfer(demo[0][:15], l_rope(0.12, 120.0), demo[:, 14]).registration

    with pytest.raises(ValueError, match="registration"):
        tsm_transfer(demo, l_rope(0.12, 120.0), 20, registration=other)
    with pytest.raises(ValueError, match="registration"):
        tsm_transfer(demo, l_rope(0.12, 120.0), 20, variant="tangent", registration=other)


def test_an_unordered_cloud_is_refused_naming_test_points():
    demo = straightening_demo()
    rng = np.random.default_rng(0)
    cloud = l_rope()[rng.permutation(21)]
    with pytest.raises(ValueError, match="`test_points` to be a curve's nodes in order"):
        tsm_transfer(demo, cloud, 20)
    with pytest.raises(ValueError, match="`test_points` to be a curve's nodes in order"):
        tsm_transfer(demo, cloud, 20, rope_length=curve_length(l_rope()))


@pytest.mark.parametrize("scale", [1000.0, 1e-3])
def test_a_curve_far_from_the_rope_length_is_refused_naming_both(scale):
    demo, test = straightening_demo(), l_rope()
    length = curve_length(test)
    with pytest.raises(
        ValueError, match="`test_points` to be a curve within a factor 3 of `rope_length`"
    ):
        tsm_transfer(demo, test * scale, 20, rope_length=length)
    tsm_transfer(demo, test, 20, rope_length=2.5 * length)  # within the factor: planned
