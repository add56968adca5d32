"""The MuJoCo scene behind the engine seam: the same arms, rope, grasps and severing rules as
PyBullet's, measured before they are trusted."""

import numpy as np
import pytest
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.sim.arm import HOME, downward_orientation
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import Run, execute
from tsmrpm_bench.sim.mujoco_scene import MujocoScene
from tsmrpm_bench.sim.records import Cylinder, Grasp, Motion, Step

TRAINING = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)
MUJOCO = SimConfig(engine="mujoco")


@pytest.fixture(scope="module")
def scene():
    with MujocoScene(MUJOCO) as scene:
        yield scene


def pull_free_end_to(scene, distance_m):
    nodes = TRAINING.nodes()
    direction = nodes[-1] / np.linalg.norm(nodes[-1])
    return execute(scene, nodes, (0.0, 0.0, 0.0), 20, np.array([nodes[-1], direction * distance_m]))


def test_the_rope_lies_where_it_is_placed_and_stays_at_rest(scene):
    nodes = TRAINING.nodes()
    run = Run.start(scene, nodes, (0.0, 0.0, 0.0))  # it settles for settle_s
    placed = run.nodes()
    np.testing.assert_allclose(placed[:, :2], nodes, atol=2e-4)
    np.testing.assert_allclose(placed[:, 2], MUJOCO.rope.radius_m, atol=5e-4)  # on the table
    for _ in range(1200):  # 10 s
        scene.step()
    rested = run.nodes()
    assert np.abs(rested - placed).max() < 1e-4  # creeps less than 0.1 mm in 10 s


def test_the_arms_kinematics_are_those_of_pybullet_s_arm():
    import pybullet as p
    from tsmrpm_bench.sim.arm import Arm

    client = p.connect(p.DIRECT)
    try:
        bullet = Arm(client, (0.1, -0.2, 0.7))
        with MujocoScene(MUJOCO) as scene:
            arm = scene.free_arm
            arm.place((0.1, -0.2, 0.7))
            rng = np.random.default_rng(0)
            for joints in [HOME, *rng.uniform(-1.0, 1.0, (5, 6))]:
                bullet.set_joints(joints)
                arm.set_joints(joints)
                for ours, theirs in zip(arm.tcp_pose(), bullet.tcp_pose(), strict=True):
                    np.testing.assert_allclose(ours, theirs, atol=1e-6)
    finally:
        p.disconnect(client)


def test_ik_reaches_a_downward_pose_and_leaves_the_arm_where_it_was(scene):
    arm = scene.free_arm
    arm.place((0.0, 0.6, -np.pi / 2))
    before = arm.tcp_pose()[0]
    target = np.array([0.25, 0.1, 0.05])

    solution = arm.solve(target, 0.4)

    assert solution.error_m < 1e-6
    np.testing.assert_allclose(arm.tcp_pose()[0], before)
    arm.set_joints(solution.joints)
    position, rotation = arm.tcp_pose()
    np.testing.assert_allclose(position, target, atol=1e-6)
    np.testing.assert_allclose(rotation, downward_orientation(0.4), atol=1e-5)


def test_a_pull_to_38_cm_keeps_every_segment_2_cm_and_does_not_sever(scene):
    result = pull_free_end_to(scene, 0.38)

    assert result.status == "ok" and not result.severed
    assert result.max_executed_distance_m == pytest.approx(0.38, abs=2e-3)
    lengths = np.linalg.norm(np.diff(result.final_nodes, axis=0), axis=1)
    np.testing.assert_allclose(lengths, 0.02, atol=1e-9)  # reduced coordinates: exact
    # The grasped end followed the gripper (a point grasp is a soft constraint).
    end = TRAINING.nodes()[-1]
    assert np.linalg.norm(result.final_nodes[-1, :2] - 0.38 * end / np.linalg.norm(end)) < 3e-3


def test_a_pull_to_45_cm_severs_the_rope_by_the_pybullet_scene_s_rule(scene):
    result = pull_free_end_to(scene, 0.45)

    assert result.status == "ok"
    assert result.severed and result.severed_frame == 1
    length = MUJOCO.rope.length_m
    assert length < result.max_executed_distance_m <= length + MUJOCO.sever_tolerance_m + 1e-3
    assert np.all(np.isfinite(result.final_nodes))


def test_a_rigid_grasp_holds_the_root_s_position_and_direction(scene):
    nodes = TRAINING.nodes()
    result = execute(scene, nodes, (0.0, 0.0, 0.0), 20, np.array([nodes[-1], [0.3, 0.2]]))

    assert result.status == "ok"
    final = result.final_nodes
    np.testing.assert_allclose(final[0, :2], [0.0, 0.0], atol=1e-3)
    heading = (final[1] - final[0])[:2] / 0.02
    np.testing.assert_allclose(heading, [1.0, 0.0], atol=0.05)  # the root segment along +x


@pytest.mark.parametrize("radius_m", [0.02, 0.005])
def test_the_rope_does_not_pass_through_a_post_at_the_paper_s_speed(scene, radius_m):
    # The free end swept left at 0.3 m/s (the paper's speed) over a post that stands in the
    # rope's way: the rope meets the post and wraps it, its axis never inside the post.
    nodes = TRAINING.nodes()
    post = Cylinder(0.1, 0.12, radius_m, 0.10)
    run = Run.start(scene, nodes, (0.0, 0.0, 0.0), (post,))
    path = np.array([[0.2, 0.2, 0.005], [0.0, 0.25, 0.005], [-0.1, 0.25, 0.005]])
    step = Step(
        grasps=(Grasp("root", 0, 0.0, rigid=True), Grasp("free", 20, 0.0)),
        motions=(Motion("free", path, np.zeros(3)),),
    )
    closest = []

    def distance_to_the_post():
        start, end = run.nodes()[:-1, :2], run.nodes()[1:, :2]
        axis = np.array([post.x_m, post.y_m])
        along = np.clip(((axis - start) * (end - start)).sum(1) / ((end - start) ** 2).sum(1), 0, 1)
        closest.append(np.linalg.norm(start + along[:, None] * (end - start) - axis, axis=1).min())

    run.on_tick = distance_to_the_post
    assert run.perform(step) is None
    touching = post.radius_m + MUJOCO.rope.radius_m
    assert touching - 3e-3 < min(closest) < touching + 1e-3  # it pressed on the post, not through


def test_the_same_trial_is_identical_after_other_trials_and_in_a_fresh_scene(scene):
    first = pull_free_end_to(scene, 0.38)
    pull_free_end_to(scene, 0.45)  # another trial between
    again = pull_free_end_to(scene, 0.38)
    with MujocoScene(MUJOCO) as fresh:
        anew = pull_free_end_to(fresh, 0.38)
    for other in (again, anew):
        np.testing.assert_array_equal(other.final_nodes, first.final_nodes)
        np.testing.assert_array_equal(other.gripper_distances, first.gripper_distances)


@pytest.mark.parametrize(
    "segments, length_m, radius_m, end",
    [(60, 0.01, 0.004, [0.3, 0.3]), (100, 0.01, 0.004, [0.35, 0.35])],
    ids=["the loop's 60 cm rope", "a 1 m rope of 100 segments"],
)
def test_a_long_rope_lies_at_rest_and_follows_a_pull(segments, length_m, radius_m, end):
    # PyBullet keeps at most 31 segments right (sim.config.PYBULLET_MAX_SEGMENTS); MuJoCo's
    # rope is not bound by that buffer. The rope lies in an L within the free arm's reach.
    from tsmrpm_bench.sim.config import RopeConfig

    rope = RopeConfig(segments=segments, segment_length_m=length_m, radius_m=radius_m)
    config = SimConfig(engine="mujoco", rope=rope)
    nodes = RopeState(0.0, 0.0, 0.0, segments * length_m / 2, 90.0).nodes(rope.length_m, segments)
    with MujocoScene(config) as scene:
        start = Run.start(scene, nodes, (0.0, 0.0, 0.0)).nodes()
        result = execute(scene, nodes, (0.0, 0.0, 0.0), segments, np.array([nodes[-1], end]))
    np.testing.assert_allclose(start[:, :2], nodes, atol=1e-3)  # at rest where it was laid
    assert result.status == "ok" and not result.severed
    lengths = np.linalg.norm(np.diff(result.final_nodes, axis=0), axis=1)
    np.testing.assert_allclose(lengths, rope.segment_length_m, atol=1e-9)
    assert np.linalg.norm(result.final_nodes[-1, :2] - end) < 3e-3


def test_a_rope_whose_physics_blew_up_reads_nan():
    # MuJoCo resets a state whose velocities blew up to the model's own; the rope then
    # reads NaN, which the run reports as a sim_error, rather than a rope at the origin.
    import mujoco

    with MujocoScene(MUJOCO) as scene:
        scene.build(TRAINING.nodes(), (0.0, 0.0, 0.0))
        scene.data.qvel[:] = 1e30
        scene.step()
        assert scene.data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number > 0
        assert np.isnan(scene.rope.nodes()).all()
        scene.build(TRAINING.nodes(), (0.0, 0.0, 0.0))  # the next trial starts clean
        assert np.isfinite(scene.rope.nodes()).all()


def _crossing_rope(radius_m: float) -> np.ndarray:
    """The paper's rope lying in a loop whose last part crosses over its first: 7 segments
    along +x, 9 turning left by 30 degrees each (the last two rising by a radius each), 4
    along -y at three radii above the table, across the first part."""
    nodes = [np.array([0.0, 0.0, radius_m])]
    for segment in range(20):
        heading = np.radians(30.0 * min(max(segment - 6, 0), 9))
        pitch = np.arcsin(radius_m / 0.02) if segment in (13, 14) else 0.0
        step = [np.cos(pitch) * np.cos(heading), np.cos(pitch) * np.sin(heading), np.sin(pitch)]
        nodes.append(nodes[-1] + 0.02 * np.array(step))
    return np.array(nodes)


def _strand_gap(nodes: np.ndarray, first: range, second: range) -> float:
    """The least distance between the axes of two parts of the rope (segments `first` and
    `second`), each segment sampled at 11 points."""
    t = np.linspace(0.0, 1.0, 11)[:, None]

    def points(segments):
        return np.concatenate([nodes[k] + t * (nodes[k + 1] - nodes[k]) for k in segments])

    return float(np.linalg.norm(points(first)[:, None] - points(second)[None], axis=2).min())


def test_a_strand_lifted_from_under_another_at_the_paper_s_speed_does_not_pass_through_it():
    # The under strand grasped below the crossing and lifted 10 cm at 0.3 m/s: the strand on
    # it is pushed up and aside, never through (PyBullet's 4 mm capsules tunnel at this speed).
    from tsmrpm_bench.sim.config import RopeConfig
    from tsmrpm_bench.tasks import crossings_from_above

    config = SimConfig(engine="mujoco", rope=RopeConfig(self_collision=True))
    radius = config.rope.radius_m
    with MujocoScene(config) as scene:
        run = Run.start(scene, _crossing_rope(radius), (0.0, 0.0, 0.0))
        ((under, over, over_on_top),) = crossings_from_above(run.nodes())
        assert over_on_top
        near, far = round(under), round(over)
        first, second = range(near - 3, near + 3), range(far - 3, min(far + 3, 20))
        start = run.nodes()[near]
        lift = Motion("free", np.array([start, start + [0.0, 0.0, 0.10]]), np.zeros(2))
        gaps, flipped = [], []

        def watch():
            nodes = run.nodes()
            gaps.append(_strand_gap(nodes, first, second))
            flipped.extend(c for c in crossings_from_above(nodes) if not c[2])

        run.on_tick = watch
        assert run.perform(Step(grasps=(Grasp("free", near, 0.0),), motions=(lift,))) is None
        lifted = run.nodes()[near, 2]
    assert lifted > 0.09  # the grasped node went up with the gripper
    assert not flipped  # the under strand never came out on top of the other
    assert min(gaps) > 2 * radius - 1e-3  # the strands' surfaces met, at most 1 mm deep
