"""The paper's rope: rigid segments on spherical joints, one PyBullet multibody chain.

Reduced coordinates keep every segment its exact length, as the paper's inextensible rope.
Segment k has its link frame at node k with its x axis along the segment; node N is the far end
of the last segment. PyBullet's hidden spherical-joint motors, which would make the chain a
stiff rod, are turned off; `bending_friction_nm` > 0 keeps them as weak velocity motors that act
as friction-like bending resistance, at a higher step cost.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation
from tsmrpm_bench.sim.config import RopeConfig
from tsmrpm_bench.sim.looks import color_body

from tsmrpm.rotations import frames_along

ROPE_RGBA = (0.85, 0.1, 0.1, 1.0)


class Rope:
    """A rope body in one PyBullet client; build it with `Rope.create`."""

    def __init__(self, client: int, body: int, config: RopeConfig):
        self.client = client
        self.body = body
        self.config = config
        self._links = list(range(config.segments - 1))

    @classmethod
    def create(cls, client: int, config: RopeConfig = RopeConfig()) -> Rope:
        """Add a straight rope along +x at the origin to `client`."""
        length, radius = config.segment_length_m, config.radius_m
        along_x = p.getQuaternionFromEuler([0.0, np.pi / 2, 0.0])
        geometry = p.GEOM_CYLINDER if config.shape == "cylinder" else p.GEOM_CAPSULE
        # A capsule's caps stick out by one radius at each end; shorten its cylinder to match.
        height = length if config.shape == "cylinder" else max(length - 2 * radius, 1e-4)
        collision = p.createCollisionShape(
            geometry,
            radius=radius,
            height=height,
            collisionFramePosition=[length / 2, 0, 0],
            collisionFrameOrientation=along_x,
            physicsClientId=client,
        )
        links = config.segments - 1
        body = p.createMultiBody(
            baseMass=config.segment_mass_kg,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=-1,  # drawn by its collision shapes (sim.looks)
            basePosition=[0, 0, radius],
            baseInertialFramePosition=[length / 2, 0, 0],
            linkMasses=[config.segment_mass_kg] * links,
            linkCollisionShapeIndices=[collision] * links,
            linkVisualShapeIndices=[-1] * links,
            linkPositions=[[length, 0, 0]] * links,
            linkOrientations=[[0, 0, 0, 1]] * links,
            linkInertialFramePositions=[[length / 2, 0, 0]] * links,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * links,
            linkParentIndices=list(range(links)),
            linkJointTypes=[p.JOINT_SPHERICAL] * links,
            linkJointAxis=[[0, 0, 1]] * links,
            # Neighbours never collide (their shared end is the joint); others do with it.
            flags=p.URDF_USE_SELF_COLLISION if config.self_collision else 0,
            physicsClientId=client,
        )
        color_body(client, body, range(-1, links), ROPE_RGBA)
        rope = cls(client, body, config)
        rope._set_dynamics()
        return rope

    def _set_dynamics(self) -> None:
        config = self.config
        mass, length, radius = config.segment_mass_kg, config.segment_length_m, config.radius_m
        transverse = mass * (3 * radius**2 + length**2) / 12
        inertia = [transverse * config.inertia_scale] * 3
        for link in range(-1, config.segments - 1):
            p.changeDynamics(
                self.body, link, localInertiaDiagonal=inertia, physicsClientId=self.client
            )
            p.changeDynamics(
                self.body,
                link,
                lateralFriction=config.lateral_friction,
                rollingFriction=config.rolling_friction,
                spinningFriction=config.spinning_friction,
                jointDamping=config.joint_damping,
                linearDamping=config.linear_damping,
                angularDamping=config.angular_damping,
                physicsClientId=self.client,
            )
        self.release_motors()

    def release_motors(self) -> None:
        """Turn the hidden position motors into velocity motors of `bending_friction_nm`."""
        force = [self.config.bending_friction_nm] * 3
        for joint in range(self.config.segments - 1):
            p.setJointMotorControlMultiDof(
                self.body,
                joint,
                p.POSITION_CONTROL,
                targetPosition=[0, 0, 0, 1],
                targetVelocity=[0, 0, 0],
                positionGain=0,
                velocityGain=1,
                force=force,
                physicsClientId=self.client,
            )

    def place(self, nodes: np.ndarray, height_m: float | None = None) -> None:
        """Put the rope at rest on the polyline `nodes`, (segments + 1, 2) on the table at
        `height_m` (default: its radius, so it lies on a table at z = 0) or (segments + 1, 3).

        The segment directions are taken from the polyline; its segment lengths must match.
        """
        nodes = np.asarray(nodes, dtype=float)
        expected = self.config.segments + 1
        if nodes.ndim != 2 or nodes.shape[0] != expected or nodes.shape[1] not in (2, 3):
            raise ValueError(
                f"Expected `nodes` to have shape ({expected}, 2) or ({expected}, 3), "
                f"got {nodes.shape}."
            )
        if nodes.shape[1] == 2:
            height = self.config.radius_m if height_m is None else height_m
            nodes = np.column_stack([nodes, np.full(len(nodes), height)])
        steps = np.diff(nodes, axis=0)
        lengths = np.linalg.norm(steps, axis=1)
        if not np.allclose(lengths, self.config.segment_length_m, atol=1e-6):
            raise ValueError(
                f"Expected `nodes` spaced by {self.config.segment_length_m} m, got segment "
                f"lengths from {lengths.min():.6f} to {lengths.max():.6f} m."
            )
        # Re-adding each segment to the collision world drops its contact points and their
        # warm-started impulses (group and mask are PyBullet's for a dynamic link), so a placed
        # rope carries nothing of where it was.
        for link in range(-1, self.config.segments - 1):
            p.setCollisionFilterGroupMask(self.body, link, 1, -1, physicsClientId=self.client)
        frames = frames_along(steps / lengths[:, None])  # (segments, 3, 3), x along a segment
        rotations = Rotation.from_matrix(frames)
        com = nodes[0] + frames[0][:, 0] * self.config.segment_length_m / 2
        p.resetBasePositionAndOrientation(
            self.body, com, rotations[0].as_quat(), physicsClientId=self.client
        )
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        relative = (rotations[:-1].inv() * rotations[1:]).as_quat()
        for joint, quaternion in enumerate(relative):
            p.resetJointStateMultiDof(
                self.body, joint, quaternion, targetVelocity=[0, 0, 0], physicsClientId=self.client
            )

    def nodes(self) -> np.ndarray:
        """The segment end points, (segments + 1, 3), root first."""
        return self.nodes_and_speed()[0]

    def nodes_and_speed(self) -> tuple[np.ndarray, float]:
        """The nodes (see `nodes`) and the largest linear speed of any segment (m/s),
        from one read of the link states."""
        client, length = self.client, self.config.segment_length_m
        com, orientation = p.getBasePositionAndOrientation(self.body, physicsClientId=client)
        states = p.getLinkStates(
            self.body,
            self._links,
            computeLinkVelocity=True,
            computeForwardKinematics=True,
            physicsClientId=client,
        )
        # In plain floats: a tick reads this, and NumPy's per-call cost on 3-vectors would be
        # most of it. A segment's x axis is the first column of its rotation matrix.
        base_axis = p.getMatrixFromQuaternion(orientation)[0::3]
        last_position, last_orientation = states[-1][4:6]
        last_axis = p.getMatrixFromQuaternion(last_orientation)[0::3]
        nodes = np.array(
            [
                [c - a * length / 2 for c, a in zip(com, base_axis, strict=True)],
                *(state[4] for state in states),
                [e + a * length for e, a in zip(last_position, last_axis, strict=True)],
            ]
        )
        base_velocity = p.getBaseVelocity(self.body, physicsClientId=client)[0]
        squared = max(
            x * x + y * y + z * z for x, y, z in (base_velocity, *(state[6] for state in states))
        )
        return nodes, math.sqrt(squared)
