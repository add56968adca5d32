"""One LR Mate 200iD/7L-class arm: IK towards a downward-pointing gripper pose, checked by FK.

The arms are kinematic: each control tick sets the joints to the IK solution, limited by the
joint velocity limits, so the motion is exact and deterministic; they do not collide with the
rope, the table or each other, and hold the rope only through grasp constraints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from tsmrpm_bench.assets import arm_urdf

ARM_JOINTS = tuple(f"joint_{k}" for k in range(1, 7))
TCP_LINK = "tcp"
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


class Arm:
    """An arm body in one client, placed with its base at (x, y, yaw) on the table."""

    def __init__(self, client: int, base_xy_yaw: tuple[float, float, float]):
        self.client = client
        x, y, yaw = base_xy_yaw
        self.body = p.loadURDF(
            arm_urdf(),
            basePosition=[x, y, 0.0],
            baseOrientation=p.getQuaternionFromEuler([0.0, 0.0, yaw]),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        names = {}
        lower, upper, velocity = [], [], []
        for index in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, index, physicsClientId=client)
            names[info[1].decode()] = index
            names[info[12].decode()] = index
        self.joints = [names[name] for name in ARM_JOINTS]
        for joint in self.joints:
            info = p.getJointInfo(self.body, joint, physicsClientId=client)
            lower.append(info[8])
            upper.append(info[9])
            velocity.append(info[11])
        self.tcp = names[TCP_LINK]
        self.lower, self.upper = np.array(lower), np.array(upper)
        self.max_velocity = np.array(velocity)
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=client)):
            p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=client)
            # Massless links are kinematic: gravity and the rope cannot move them.
            p.changeDynamics(self.body, link, mass=0.0, physicsClientId=client)
        self.set_joints(HOME)

    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.body, self.joints, physicsClientId=self.client)
        return np.array([state[0] for state in states])

    def set_joints(self, joints: np.ndarray) -> None:
        p.resetJointStatesMultiDof(
            self.body,
            self.joints,
            [[float(value)] for value in joints],
            [[0.0]] * len(self.joints),
            physicsClientId=self.client,
        )

    def tcp_position(self) -> np.ndarray:
        """World position (3,) of the TCP."""
        state = p.getLinkState(
            self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.asarray(state[4])

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the TCP."""
        state = p.getLinkState(
            self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.client
        )
        rotation = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.asarray(state[4]), rotation

    def solve(self, position: np.ndarray, yaw: float, refinements: int = 4) -> IKResult:
        """Joints putting the TCP at `position` pointing down at `yaw`, seeded with the current
        joints; the result is clipped to the joint limits and its error measured by FK."""
        client = self.client
        seed = self.joint_positions()
        target_orientation = _downward_quaternion(yaw)
        # With currentPositions given, PyBullet reads the target in the base's COM frame.
        base_position, base_orientation = p.getBasePositionAndOrientation(
            self.body, physicsClientId=client
        )
        inverse = p.invertTransform(base_position, base_orientation)
        local_position, local_orientation = p.multiplyTransforms(
            *inverse, list(position), target_orientation
        )
        joints = seed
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
                physicsClientId=client,
            )
            joints = np.clip(np.asarray(solution[: len(self.joints)]), self.lower, self.upper)
            self.set_joints(joints)
            error = float(np.linalg.norm(self.tcp_position() - position))
            if error < 1e-5:
                break
        self.set_joints(seed)
        return IKResult(joints=joints, error_m=error)


def _downward_quaternion(yaw: float) -> list[float]:
    """(x, y, z, w) of :func:`downward_orientation`: half a turn about (cos, sin)(yaw / 2)."""
    return [float(np.cos(yaw / 2)), float(np.sin(yaw / 2)), 0.0, 0.0]
