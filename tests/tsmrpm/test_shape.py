import numpy as np
import pytest

from tests.tsmrpm.ropes import l_rope, rotation_2d
from tsmrpm import shape_distortion, shape_rms_distance, stretch_check


def test_shape_distortion_is_near_zero_for_a_rigidly_moved_copy_and_grows_with_bending():
    straight = l_rope(corner_deg=180.0)
    moved = straight @ rotation_2d(0.3).T + [0.05, 0.02]

    same = shape_distortion(straight, moved)
    slightly_bent = shape_distortion(straight, l_rope(corner_deg=150.0))
    bent = shape_distortion(straight, l_rope(corner_deg=90.0))

    assert abs(same) < 1e-8
    assert same < slightly_bent < bent


def test_shape_rms_distance_ignores_rigid_motion_and_resolution():
    rope = l_rope(first_side=0.14, corner_deg=120.0)
    moved = rope @ rotation_2d(-1.0).T + [0.3, 0.1]
    finer = l_rope(first_side=0.14, corner_deg=120.0, nodes=41)

    assert shape_rms_distance(rope, moved) == pytest.approx(0.0, abs=1e-12)
    assert shape_rms_distance(rope, finer) == pytest.approx(0.0, abs=1e-12)


def test_shape_rms_distance_of_a_straight_and_an_l_rope():
    straight = l_rope(corner_deg=180.0)
    bent = l_rope(corner_deg=90.0)

    distance = shape_rms_distance(straight, bent)

    assert 0.03 < distance < 0.2  # centimetres apart, in metres
    assert shape_rms_distance(bent, straight) == pytest.approx(distance, rel=1e-9)


def test_stretch_check_with_a_fixed_root_and_with_a_moving_root():
    grasp = np.array([[0.2, 0.2], [0.3, 0.2], [0.41, 0.0], [0.39, 0.0]])

    fixed = stretch_check([0.0, 0.0], grasp, 0.4)
    moving = stretch_check(np.array([[0.0, 0.0], [0.0, 0.0], [0.05, 0.0], [0.0, 0.0]]), grasp, 0.4)

    assert fixed.overstretched and fixed.max_distance == pytest.approx(0.41)
    np.testing.assert_allclose(fixed.distances, np.linalg.norm(grasp, axis=1))
    assert not moving.overstretched and moving.max_distance == pytest.approx(0.39)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (([0.0, 0.0, 0.0], np.zeros((3, 2)), 0.4), r"`root_positions` to have shape \(N, 2\)"),
        (
            (np.zeros((2, 2)), np.zeros((3, 2)), 0.4),
            r"`root_positions` to have shape \(n,\) or \(3, 2\)",
        ),
        (([0.0, 0.0], np.zeros((3, 2)), 0.0), "`length`"),
        (([0.0, 0.0], np.zeros((3, 5)), 0.4), "`grasp_positions`"),
    ],
)
def test_stretch_check_bad_input(arguments, message):
    with pytest.raises(ValueError, match=message):
        stretch_check(*arguments)
