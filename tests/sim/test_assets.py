"""The arm and table URDFs load in PyBullet, hold still, and match the published kinematics."""

import math
import xml.etree.ElementTree as ElementTree

import numpy as np
import pybullet
import pytest
from tsmrpm_bench.assets import arm_urdf, table_urdf

# (name, origin xyz, axis, lower deg, upper deg, velocity deg/s) of the LR Mate 200iD/7L,
# as ROS-Industrial fanuc_lrmate200id_support publishes them
JOINTS = [
    ("joint_1", (0.0, 0.0, 0.330), (0, 0, 1), -170, 170, 370),
    ("joint_2", (0.050, 0.0, 0.0), (0, 1, 0), -100, 145, 310),
    ("joint_3", (0.0, 0.0, 0.440), (0, -1, 0), -70, 213, 410),
    ("joint_4", (0.0, 0.0, 0.035), (-1, 0, 0), -190, 190, 550),
    ("joint_5", (0.420, 0.0, 0.0), (0, -1, 0), -125, 125, 545),
    ("joint_6", (0.080, 0.0, 0.0), (-1, 0, 0), -360, 360, 1000),
]
TCP_OFFSET = 0.10


@pytest.fixture
def client():
    cid = pybullet.connect(pybullet.DIRECT)
    yield cid
    pybullet.disconnect(physicsClientId=cid)


def load_arm(cid, flags=0):
    return pybullet.loadURDF(
        arm_urdf(), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, flags=flags, physicsClientId=cid
    )


def joint_infos(cid, body):
    n = pybullet.getNumJoints(body, physicsClientId=cid)
    return [pybullet.getJointInfo(body, i, physicsClientId=cid) for i in range(n)]


def link_index(cid, body, name):
    for info in joint_infos(cid, body):
        if info[12].decode() == name:
            return info[0]
    raise KeyError(name)


def revolute_indices(cid, body):
    return {
        info[1].decode(): info[0]
        for info in joint_infos(cid, body)
        if info[2] == pybullet.JOINT_REVOLUTE
    }


def set_q(cid, body, q):
    idx = revolute_indices(cid, body)
    for (name, *_), qi in zip(JOINTS, q, strict=True):
        pybullet.resetJointState(body, idx[name], qi, 0.0, physicsClientId=cid)


def link_frame(cid, body, link):
    state = pybullet.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)
    pos = np.array(state[4])
    rot = np.array(pybullet.getMatrixFromQuaternion(state[5], physicsClientId=cid)).reshape(3, 3)
    return pos, rot


def _rot(axis, angle):
    """Rotation matrix about a unit axis (Rodrigues)."""
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def _transform(rot, xyz):
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = xyz
    return t


def numpy_fk(q):
    """tool0 and tcp poses (4x4) in the base frame: product of the joint transforms of the table."""
    t = np.eye(4)
    for (_, xyz, axis, *_), qi in zip(JOINTS, q, strict=True):
        t = t @ _transform(np.eye(3), xyz) @ _transform(_rot(axis, qi), np.zeros(3))
    # flange: identity; tool0: rpy (pi, -pi/2, 0) = Rz(0) Ry(-pi/2) Rx(pi)
    tool0 = t @ _transform(_rot((0, 1, 0), -math.pi / 2) @ _rot((1, 0, 0), math.pi), np.zeros(3))
    tcp = tool0 @ _transform(np.eye(3), (0.0, 0.0, TCP_OFFSET))
    return tool0, tcp


def test_arm_and_table_load_and_hold_still(client):
    pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
    pybullet.setTimeStep(1.0 / 240.0, physicsClientId=client)
    table = pybullet.loadURDF(table_urdf(), [0, 0, 0], useFixedBase=True, physicsClientId=client)
    arm = load_arm(client, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    assert table >= 0 and arm >= 0
    idx = revolute_indices(client, arm)
    joints = [idx[name] for name, *_ in JOINTS]
    forces = [joint_infos(client, arm)[j][10] for j in joints]
    set_q(client, arm, np.zeros(6))
    pybullet.setJointMotorControlArray(
        arm,
        joints,
        pybullet.POSITION_CONTROL,
        targetPositions=[0.0] * 6,
        forces=forces,
        physicsClientId=client,
    )
    n_links = pybullet.getNumJoints(arm, physicsClientId=client)
    for _ in range(240):
        pybullet.stepSimulation(physicsClientId=client)
    for link in range(n_links):
        state = pybullet.getLinkState(
            arm,
            link,
            computeLinkVelocity=True,
            computeForwardKinematics=True,
            physicsClientId=client,
        )
        assert np.all(np.isfinite(np.concatenate([np.ravel(s) for s in state])))
    q = np.array([s[0] for s in pybullet.getJointStates(arm, joints, physicsClientId=client)])
    assert np.all(np.isfinite(q))
    assert np.max(np.abs(q)) < 0.05
    # The table collides as the plane z = 0 and is drawn as a 1.2 m x 1.2 m box below it.
    (collision,) = pybullet.getCollisionShapeData(table, -1, physicsClientId=client)
    assert collision[2] == pybullet.GEOM_PLANE
    (visual,) = pybullet.getVisualShapeData(table, physicsClientId=client)
    assert visual[2] == pybullet.GEOM_BOX
    assert visual[3] == pytest.approx((1.2, 1.2, 0.04))
    assert visual[5][2] + visual[3][2] / 2 == pytest.approx(0.0)
    ball = pybullet.createMultiBody(
        baseMass=0.01,
        baseCollisionShapeIndex=pybullet.createCollisionShape(
            pybullet.GEOM_SPHERE, radius=0.01, physicsClientId=client
        ),
        basePosition=[0.3, -0.2, 0.05],
        physicsClientId=client,
    )
    for _ in range(240):
        pybullet.stepSimulation(physicsClientId=client)
    resting = pybullet.getBasePositionAndOrientation(ball, physicsClientId=client)[0]
    assert resting[2] == pytest.approx(0.01, abs=1e-3)


def test_fk_at_zero(client):
    arm = load_arm(client)
    set_q(client, arm, np.zeros(6))
    pos, rot = link_frame(client, arm, link_index(client, arm, "tool0"))
    np.testing.assert_allclose(pos, [0.55, 0.0, 0.805], atol=1e-6)
    np.testing.assert_allclose(rot[:, 2], [1.0, 0.0, 0.0], atol=1e-6)
    tcp, _ = link_frame(client, arm, link_index(client, arm, "tcp"))
    np.testing.assert_allclose(tcp, [0.65, 0.0, 0.805], atol=1e-6)


def test_joint_limits_and_velocities(client):
    arm = load_arm(client)
    infos = joint_infos(client, arm)
    moving = [info for info in infos if info[2] != pybullet.JOINT_FIXED]
    assert [info[1].decode() for info in moving] == [name for name, *_ in JOINTS]
    assert all(info[2] == pybullet.JOINT_REVOLUTE for info in moving)
    for info, (_, _xyz, axis, lo, hi, vel) in zip(moving, JOINTS, strict=True):
        assert info[8] == pytest.approx(math.radians(lo), abs=1e-9)
        assert info[9] == pytest.approx(math.radians(hi), abs=1e-9)
        assert info[11] == pytest.approx(math.radians(vel), abs=1e-9)
        assert info[10] > 0
        np.testing.assert_allclose(info[13], axis, atol=1e-12)


@pytest.mark.parametrize(
    "q_deg",
    [(30.0, -20.0, 45.0, 60.0, -50.0, 90.0), (-120.0, 80.0, -60.0, -150.0, 110.0, -300.0)],
)
def test_fk_matches_numpy_chain(client, q_deg):
    q = np.radians(q_deg)
    arm = load_arm(client)
    set_q(client, arm, q)
    tool0_expected, tcp_expected = numpy_fk(q)
    pos, rot = link_frame(client, arm, link_index(client, arm, "tool0"))
    np.testing.assert_allclose(pos, tool0_expected[:3, 3], atol=1e-6)
    np.testing.assert_allclose(rot, tool0_expected[:3, :3], atol=1e-6)
    tcp, _ = link_frame(client, arm, link_index(client, arm, "tcp"))
    np.testing.assert_allclose(tcp, tcp_expected[:3, 3], atol=1e-6)


def test_numpy_fk_at_zero_is_the_published_point():
    tool0, tcp = numpy_fk(np.zeros(6))
    np.testing.assert_allclose(tool0[:3, 3], [0.55, 0.0, 0.805], atol=1e-12)
    np.testing.assert_allclose(tcp[:3, 3], [0.65, 0.0, 0.805], atol=1e-12)


def _shapes(element, tag):
    """The (origin, geometry) of each <tag> of a URDF link, as text without whitespace."""
    shapes = []
    for shape in element.findall(tag):
        origin = shape.find("origin")
        geometry = shape.find("geometry")[0]
        shapes.append(
            (dict(origin.attrib) if origin is not None else {}, geometry.tag, geometry.attrib)
        )
    return shapes


def test_every_visual_of_the_arm_is_the_collision_shape_it_colours():
    # The scene draws the arms by their collision shapes, coloured by the <visual>s
    # (sim.looks): each link's k-th <visual> must be its k-th <collision>. (The table is drawn
    # by its visual box: it collides as a plane.)
    links = ElementTree.parse(arm_urdf()).getroot().findall("link")
    assert links
    for link in links:
        assert _shapes(link, "visual") == _shapes(link, "collision"), link.get("name")
