"""One LR Mate 200iD/7L-class arm: IK towards a downward-pointing gripper pose, checked by FK.

The arms are kinematic: each control tick sets the joints to the IK solution, limited by the
joint velocity limits, so the motion is exact and deterministic; they do not collide with the
rope, the table or each other, and hold the rope only through grasp constraints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p
from tsmrpm_bench.assets import arm_urdf
from tsmrpm_bench.sim.looks import URDF_FLAGS, color_urdf_body

ARM_JOINTS = tuple(f"joint_{k}" for k in range(1, 7))
TCP_LINK = "tcp"
# The arm's reach from its shoulder (joint 2's axis) and the shoulder's height above the base
# (assets/lrmate200id7l/README.md): no TCP pose lies farther from the base.
REACH_M = 0.911
SHOULDER_HEIGHT_M = 0.33
# A bent-elbow posture that keeps IK away from the stretched-out singularity.
HOME = np.radians([0.0, 20.0, -10.0, 0.0, -80.0, 0.0])


def downward_orientation(yaw: float) -> np.ndarray:
    """Gripper frame with its approach axis (z) pointing down and its x axis at `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class IKResult:
    joints: np.ndarray
    error_m: float


@dataclass(frozen=True)
class _Layout:
    """What an arm's URDF says of its joints, read from its first load in a process."""

    links: dict[str, int]  # link name -> link index (the base is -1)
    joints: list[int]
    tcp: int
    lower: np.ndarray
    upper: np.ndarray
    max_velocity: np.ndarray
    link_count: int


_LAYOUTS: dict[str, _Layout] = {}


def _layout(client: int, body: int, path: str) -> _Layout:
    if path not in _LAYOUTS:
        links, names = {"base_link": -1}, {}
        count = p.getNumJoints(body, physicsClientId=client)
        for index in range(count):
            info = p.getJointInfo(body, index, physicsClientId=client)
            names[info[1].decode()] = names[info[12].decode()] = index
            links[info[12].decode()] = index
        joints = [names[name] for name in ARM_JOINTS]
        infos = [p.getJointInfo(body, joint, physicsClientId=client) for joint in joints]
        _LAYOUTS[path] = _Layout(
            links=links,
            joints=joints,
            tcp=names[TCP_LINK],
            lower=np.array([info[8] for info in infos]),
            upper=np.array([info[9] for info in infos]),
            max_velocity=np.array([info[11] for info in infos]),
            link_count=count,
        )
    return _LAYOUTS[path]


class Arm:
    """An arm body in one client, placed with its base at (x, y, yaw) on the table."""

    def __init__(self, client: int, base_xy_yaw: tuple[float, float, float]):
        self.client = client
        path = arm_urdf()
        self.body = p.loadURDF(
            path,
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE | URDF_FLAGS,
            physicsClientId=client,
        )
        layout = _layout(client, self.body, path)
        color_urdf_body(client, self.body, path, layout.links)
        self.joints, self.tcp = layout.joints, layout.tcp
        self.lower, self.upper, self.max_velocity = layout.lower, layout.upper, layout.max_velocity
        for link in range(-1, layout.link_count):
            p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=client)
            # Massless links are kinematic: gravity and the rope cannot move them.
            p.changeDynamics(self.body, link, mass=0.0, physicsClientId=client)
        # PyBullet places a base by its centre of mass: the URDF's inertial frame of base_link.
        inertial_position, inertial_orientation = p.getDynamicsInfo(
            self.body, -1, physicsClientId=client
        )[3:5]
        self._inertial_position = np.asarray(inertial_position)
        rotation = p.getMatrixFromQuaternion(inertial_orientation)
        self._inertial_rotation = np.reshape(rotation, (3, 3))
        self._zero_velocities = [[0.0]] * len(self.joints)
        self.place(base_xy_yaw)

    def place(self, base_xy_yaw: tuple[float, float, float]) -> None:
        """Stand the base at (x, y, yaw) on the table, with the joints at HOME and at rest."""
        x, y, yaw = base_xy_yaw
        # As loadURDF places a base, so that a placed arm is where a fresh load would put it,
        # bit for bit: the COM frame in double precision (PyBullet's multiplyTransforms rounds
        # to single), its orientation through a rotation matrix and back.
        orientation = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        rotation = np.reshape(p.getMatrixFromQuaternion(orientation), (3, 3))
        p.resetBasePositionAndOrientation(
            self.body,
            list(np.array([x, y, 0.0]) + rotation @ self._inertial_position),
            _bullet_quaternion(rotation @ self._inertial_rotation),
            physicsClientId=self.client,
        )
        # The base stays put until the next placing: IK targets go into its COM frame by one
        # transform, taken here.
        self._base_inverse = p.invertTransform(
            *p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        )
        self.set_joints(HOME)

    def set_joints(self, joints: np.ndarray) -> None:
        # Only this moves a kinematic arm (a physics step leaves its joints where they are),
        # so the joints and the TCP are remembered here, the TCP once it is asked for.
        self._joints = np.array(joints, dtype=float)
        self._tcp: np.ndarray | None = None
        p.resetJointStatesMultiDof(
            self.body,
            self.joints,
            [[float(value)] for value in self._joints],
            self._zero_velocities,
            physicsClientId=self.client,
        )

    def tcp_position(self) -> np.ndarray:
        """World position (3,) of the TCP (by FK, once per setting of the joints)."""
        if self._tcp is None:
            state = p.getLinkState(
                self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.client
            )
            self._tcp = np.asarray(state[4])
        return self._tcp.copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the TCP."""
        state = p.getLinkState(
            self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.client
        )
        rotation = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.asarray(state[4]), rotation

    def solve(self, position: np.ndarray, yaw: float, refinements: int = 4) -> IKResult:
        """Joints putting the TCP at `position` pointing down at `yaw`, seeded with the current
        joints; the result is clipped to the joint limits and its error measured by FK. The arm
        is left where it was."""
        seed = self._joints
        joints, error = self._reach(position, yaw, refinements)
        self.set_joints(seed)
        return IKResult(joints=joints, error_m=error)

    def step_towards(self, position: np.ndarray, yaw: float, max_step: np.ndarray) -> float:
        """Move the joints one tick towards `solve`'s solution, each by at most
        `max_step` (rad); the TCP's distance from `position` then (FK)."""
        seed = self._joints
        joints, error = self._reach(position, yaw)
        moved = seed + np.clip(joints - seed, -max_step, max_step)
        if not np.array_equal(moved, joints):  # else the arm is already there, error measured
            self.set_joints(moved)
            error = float(np.linalg.norm(self.tcp_position() - position))
        return error

    def _reach(self, position: np.ndarray, yaw: float, refinements: int = 4):
        """IK from the current joints, refined up to `refinements` times: the joints (clipped
        to the limits) and their FK error; the arm is left at those joints."""
        # With currentPositions given, PyBullet reads the target in the base's COM frame.
        local_position, local_orientation = p.multiplyTransforms(
            *self._base_inverse, list(position), _downward_quaternion(yaw)
        )
        joints = self._joints
        for _ in range(refinements):
            solution = p.calculateInverseKinematics(
                self.body,
                self.tcp,
                local_position,
                local_orientation,
                currentPositions=list(joints),
                jointDamping=[0.01] * len(self.joints),
                maxNumIterations=100,
                residualThreshold=1e-6,
                physicsClientId=self.client,
            )
            joints = np.clip(np.asarray(solution[: len(self.joints)]), self.lower, self.upper)
            self.set_joints(joints)
            error = float(np.linalg.norm(self.tcp_position() - position))
            if error < 1e-5:
                break
        return joints, error


def _bullet_quaternion(matrix: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix, computed as Bullet's btMatrix3x3::getRotation does."""
    m = matrix.tolist()
    quaternion = [0.0] * 4
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0.0:
        s = math.sqrt(trace + 1.0)
        quaternion[3] = s * 0.5
        s = 0.5 / s
        quaternion[0] = (m[2][1] - m[1][2]) * s
        quaternion[1] = (m[0][2] - m[2][0]) * s
        quaternion[2] = (m[1][0] - m[0][1]) * s
    else:
        # The largest diagonal element, ties broken as Bullet breaks them.
        bigger = m[1][1] if m[0][0] < m[1][1] else m[0][0]
        i = 2 if bigger < m[2][2] else (1 if m[0][0] < m[1][1] else 0)
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(m[i][i] - m[j][j] - m[k][k] + 1.0)
        quaternion[i] = s * 0.5
        s = 0.5 / s
        quaternion[3] = (m[k][j] - m[j][k]) * s
        quaternion[j] = (m[j][i] + m[i][j]) * s
        quaternion[k] = (m[k][i] + m[i][k]) * s
    return quaternion


def _downward_quaternion(yaw: float) -> list[float]:
    """(x, y, z, w) of `downward_orientation`: half a turn about (cos, sin)(yaw / 2)."""
    return [float(np.cos(yaw / 2)), float(np.sin(yaw / 2)), 0.0, 0.0]
