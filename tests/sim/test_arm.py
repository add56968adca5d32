import numpy as np
import pybullet as p
import pytest
from tsmrpm_bench.grid import PAPER_GRID, StateGrid
from tsmrpm_bench.sim.arm import HOME, _downward_quaternion, downward_orientation
from tsmrpm_bench.sim.records import root_frame
from tsmrpm_bench.sim.scene import Scene


@pytest.fixture(scope="module")
def scene():
    with Scene() as scene:
        yield scene


def test_ik_reaches_100_random_targets_in_the_free_arms_workspace_within_1_mm(scene):
    scene.build(PAPER_GRID.state(0).nodes(), (0.0, 0.0, 0.0))
    arm = scene.free_arm
    rng = np.random.default_rng(7)
    targets, yaws = [], rng.uniform(-np.pi, np.pi, 100)
    while len(targets) < 100:  # the band the plans use: within 40 cm of the root, y >= -10 cm
        x, y = rng.uniform(-0.4, 0.4), rng.uniform(-0.1, 0.4)
        if np.hypot(x, y) <= 0.4:
            targets.append([x, y, rng.uniform(0.005, 0.1)])

    errors, tilts = [], []
    for target, yaw in zip(np.array(targets), yaws, strict=True):
        arm.set_joints(HOME)
        solution = arm.solve(target, yaw)
        arm.set_joints(solution.joints)
        position, rotation = arm.tcp_pose()
        errors.append(np.linalg.norm(position - target))
        tilts.append(np.degrees(np.arccos(np.clip(-rotation[2, 2], -1, 1))))
        assert solution.error_m == pytest.approx(errors[-1], abs=1e-9)
        assert np.all(solution.joints >= arm.lower) and np.all(solution.joints <= arm.upper)

    assert max(errors) <= 1e-3
    assert max(tilts) < 0.5  # the gripper points down


def test_both_arms_reach_every_root_pose_of_the_grid_and_every_initial_free_end(scene):
    poses = StateGrid(l0_m=(0.2,), theta_c_deg=(90.0,))
    shapes = StateGrid(p0_x_m=(0.0,), p0_y_m=(0.0,), theta0_deg=(0.0,))
    for pose in poses.states():
        root_pose = (pose.p0_x_m, pose.p0_y_m, np.radians(pose.theta0_deg))
        scene.build(pose.nodes(), root_pose)
        origin, rotation = root_frame(root_pose)
        root = scene.root_arm.solve(np.r_[origin, 0.005], root_pose[2])
        assert root.error_m <= 1e-3, pose
        for shape in shapes.states():
            free_end = origin + rotation @ shape.nodes()[-1]
            scene.free_arm.set_joints(HOME)
            free = scene.free_arm.solve(np.r_[free_end, 0.005], 0.0)
            assert free.error_m <= 1e-3, (pose, shape)


def test_downward_orientation_points_the_approach_axis_down():
    rotation = downward_orientation(0.3)
    np.testing.assert_allclose(rotation[:, 2], [0, 0, -1])
    np.testing.assert_allclose(rotation[:, 0], [np.cos(0.3), np.sin(0.3), 0])
    assert np.linalg.det(rotation) == pytest.approx(1.0)


@pytest.mark.parametrize("yaw", [-3.0, -0.7, 0.0, 0.3, 1.9, 3.1])
def test_the_ik_target_quaternion_is_the_downward_orientation(yaw):
    matrix = np.reshape(p.getMatrixFromQuaternion(_downward_quaternion(yaw)), (3, 3))
    np.testing.assert_allclose(matrix, downward_orientation(yaw), atol=1e-12)
