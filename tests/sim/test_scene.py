import numpy as np
import pybullet as p
import pytest
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.sim.arm import HOME
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import Cylinder
from tsmrpm_bench.sim.scene import Scene


def test_the_whole_scene_loads_and_steps_for_1_s_without_nan_or_warnings(capfd):
    state = RopeState(0.1, 0.0, 15.0, 0.18, 105.0)
    with Scene() as scene:
        capfd.readouterr()
        scene.build(
            state.nodes(), (0.1, 0.0, np.radians(15.0)), fixtures=(Cylinder(0.3, 0.25, 0.02, 0.10),)
        )
        for _ in range(int(1.0 / scene.config.time_step_s)):
            scene.step()
        bodies = [
            p.getBodyUniqueId(i, physicsClientId=scene.client)
            for i in range(p.getNumBodies(physicsClientId=scene.client))
        ]
        for body in bodies:
            position, orientation = p.getBasePositionAndOrientation(
                body, physicsClientId=scene.client
            )
            assert np.all(np.isfinite(position)) and np.all(np.isfinite(orientation))
        assert np.all(np.isfinite(scene.rope.nodes()))
        assert len(bodies) == 5  # table, two arms, shaft, rope
    printed = capfd.readouterr()
    assert "warning" not in (printed.out + printed.err).lower()


def test_arms_stand_on_the_fixture_placed_at_the_root_pose():
    config = SimConfig()
    with Scene(config) as scene:
        for pose in [(0.0, 0.0, 0.0), (0.2, -0.1, np.radians(45.0))]:
            scene.build(RopeState(pose[0], pose[1], np.degrees(pose[2]), 0.2, 90.0).nodes(), pose)
            base, _ = p.getBasePositionAndOrientation(
                scene.free_arm.body, physicsClientId=scene.client
            )
            c, s = np.cos(pose[2]), np.sin(pose[2])
            x, y, _ = config.free_arm_base
            assert base[0] == pytest.approx(pose[0] + c * x - s * y, abs=0.02)
            assert base[1] == pytest.approx(pose[1] + s * x + c * y, abs=0.02)


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"time_step_s": 0.0}, "time_step_s"),
        ({"solver_iterations": 0}, "solver_iterations"),
        ({"tensile_limit_n": -1.0}, "tensile_limit_n"),
        ({"settle_s": -0.1}, "settle_s"),
    ],
)
def test_sim_config_rejects_bad_values(settings, field):
    with pytest.raises(ValueError, match=rf"SimConfig\.{field}"):
        SimConfig(**settings)


def test_every_body_is_drawn_in_its_colours():
    # No body but the table has visual shapes of its own: each is drawn by its collision
    # shapes, coloured; the table, which collides as a plane, by its visual box.
    with Scene() as scene:
        scene.build(
            RopeState(0.0, 0.0, 0.0, 0.2, 90.0).nodes(),
            (0.0, 0.0, 0.0),
            fixtures=(Cylinder(0.3, 0.2, 0.02, 0.10),),
        )
        client = scene.client
        colors = {
            body: {shape[7] for shape in p.getVisualShapeData(body, physicsClientId=client)}
            for body in range(p.getNumBodies(physicsClientId=client))
        }
        arms = {scene.root_arm.body, scene.free_arm.body}
        shapes = p.getVisualShapeData(scene.free_arm.body, physicsClientId=client)
        assert len(shapes) == 15  # the arm URDF's 15 shapes
    yellow, grey, flange = (0.98, 0.78, 0.0, 1.0), (0.25, 0.25, 0.25, 1.0), (0.6, 0.6, 0.62, 1.0)
    assert all(colors[arm] == {yellow, grey, flange} for arm in arms)
    assert colors[scene.rope.body] == {(0.85, 0.1, 0.1, 1.0)}
    (table,) = colors[0]  # loaded first; the URDF's colour, in single precision
    assert table == pytest.approx((0.55, 0.55, 0.52, 1.0), abs=1e-7)
    assert {(0.1, 0.3, 0.9, 1.0)} in colors.values()  # the shaft


def test_a_placed_arm_stands_where_a_fresh_load_puts_it_bit_for_bit():
    # A scene loads its arms once and places them for every trial; a trial's rows are those
    # of arms loaded at their place only if the base and every link are, to the last bit.
    from tsmrpm_bench.assets import arm_urdf
    from tsmrpm_bench.sim.arm import Arm
    from tsmrpm_bench.sim.looks import URDF_FLAGS

    client = p.connect(p.DIRECT)
    try:
        arm = Arm(client, (0.3, -0.2, 1.0))
        rng = np.random.default_rng(3)
        for x, y, yaw in rng.uniform([-0.8, -0.8, -np.pi], [0.8, 0.8, np.pi], (40, 3)):
            arm.place((x, y, yaw))
            loaded = p.loadURDF(
                arm_urdf(),
                basePosition=[x, y, 0.0],
                baseOrientation=p.getQuaternionFromEuler([0.0, 0.0, yaw]),
                useFixedBase=True,
                flags=p.URDF_USE_INERTIA_FROM_FILE | URDF_FLAGS,
                physicsClientId=client,
            )
            p.resetJointStatesMultiDof(
                loaded, arm.joints, [[v] for v in HOME], [[0.0]] * 6, physicsClientId=client
            )
            assert p.getBasePositionAndOrientation(
                arm.body, physicsClientId=client
            ) == p.getBasePositionAndOrientation(loaded, physicsClientId=client)
            for link in range(p.getNumJoints(loaded, physicsClientId=client)):
                placed, fresh = (
                    p.getLinkState(b, link, computeForwardKinematics=True, physicsClientId=client)
                    for b in (arm.body, loaded)
                )
                assert placed[4:6] == fresh[4:6], link
            p.removeBody(loaded, physicsClientId=client)
    finally:
        p.disconnect(client)


def test_a_trial_keeps_no_fixture_or_grasp_of_the_one_before():
    state = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)
    shaft, other = Cylinder(0.3, 0.2, 0.02, 0.10), Cylinder(-0.2, 0.3, 0.03, 0.05)
    with Scene() as scene:
        client = scene.client
        scene.build(state.nodes(), (0.0, 0.0, 0.0), fixtures=(shaft,))
        p.createConstraint(
            scene.free_arm.body, scene.free_arm.tcp, scene.rope.body, 5, p.JOINT_POINT2POINT,
            [0, 0, 0], [0, 0, 0], [0, 0, 0], physicsClientId=client,
        )  # fmt: skip
        scene.build(state.nodes(), (0.1, 0.0, 0.0))
        assert p.getNumBodies(physicsClientId=client) == 4  # table, two arms, rope
        assert p.getNumConstraints(physicsClientId=client) == 0
        scene.build(state.nodes(), (0.1, 0.0, 0.0), fixtures=(other,))
        (body,) = scene.fixtures
        position, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
        assert p.getNumBodies(physicsClientId=client) == 5
        assert position == pytest.approx((-0.2, 0.3, 0.025))


def test_placing_the_rope_drops_its_contact_points():
    # Warm-started contact impulses are the one thing a step leaves in the world; a trial that
    # inherited them would depend on the trial before.
    state = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)
    with Scene() as scene:
        scene.build(state.nodes(), (0.0, 0.0, 0.0))
        for _ in range(20):
            scene.step()
        body, client = scene.rope.body, scene.client
        assert len(p.getContactPoints(bodyA=body, physicsClientId=client)) >= 20
        scene.rope.place(state.nodes())
        assert p.getContactPoints(bodyA=body, physicsClientId=client) == ()
