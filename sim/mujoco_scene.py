"""The dual-arm rope scene in MuJoCo: the same table, arms, rope and fixtures as `sim.scene`, for
the engine seam (`sim.engine.Scene`).

- The rope is the paper's: rigid capsules or cylinders (`RopeConfig.shape`) on ball joints,
  the first on a free joint, each segment a body whose frame sits at its node with its x axis
  along the segment, as in PyBullet's multibody; reduced coordinates keep every segment its
  exact length. Its mass, radius, friction against the table, self-collision, joint damping
  and inertia (isotropic, `inertia_scale` times a cylinder's transverse one) mean what they
  mean in PyBullet's scene. Without the scaled inertia MuJoCo's rope blows up too (3 of the
  smoke config's 48 rows, measured). PyBullet's solver settings, its velocity damping, its
  rolling and spinning friction and its bending motors have no counterpart here
  (`engines.PyBullet.own_settings`).
- The arms are kinematic, as in PyBullet: each has a model of its own, built from the
  project's URDF, for forward kinematics and a damped least-squares IK; the scene holds a
  gripper body per arm, placed at that arm's TCP each tick (a mocap body), which the rope
  meets only through a grasp.
- A grasp is an equality constraint between the gripper and the rope's segment: a weld
  (rigid: position and direction, as the root arm holds the root) or a connect (a point).
  `hold_force` reads its constraint force, which the run compares with the rope's
  `tensile_limit_n`.

The world is compiled once per set of fixtures; a trial places the rope, the arms and the
grippers anew and clears the state, so a trial is the same whether it runs first or later.
"""

from __future__ import annotations

import logging
import math
import os
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")  # MuJoCo picks its OpenGL when first imported
import mujoco  # noqa: E402 - after its OpenGL is chosen
import numpy as np
from tsmrpm_bench.assets import arm_urdf
from tsmrpm_bench.sim import camera
from tsmrpm_bench.sim.arm import HOME, IKResult, downward_orientation
from tsmrpm_bench.sim.config import RopeConfig, SimConfig
from tsmrpm_bench.sim.mujoco_render import MujocoRenderer
from tsmrpm_bench.sim.records import Cylinder, root_frame

from tsmrpm.rotations import frames_along

ARM_NAMES = ("root", "free")
TCP_BODY = "tcp"
# The contact groups: the table and fixtures (1) meet the rope (2); the rope meets itself
# only where its config asks for self-collision.
_WORLD, _ROPE = 1, 2
_IK_ITERATIONS = 200
_IK_DAMPING_MATRIX = 1e-4 * np.eye(6)  # damped least squares' lambda, times I
# MuJoCo's warnings go to this log (silent unless asked for), not to a MUJOCO_LOG.TXT in the
# working folder: a state that blew up is read from `data.warning` and becomes a sim_error row.
mujoco.set_mju_user_warning(logging.getLogger(__name__).info)
# The warnings of a state that blew up, after which MuJoCo resets it (mj_checkPos, mj_checkVel,
# mj_checkAcc).
_BLOWN_UP = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
# How things are drawn, as in PyBullet's scene (sim.rope, sim.fixtures, assets/table).
_TABLE_RGBA = (0.55, 0.55, 0.52, 1.0)
_ROPE_RGBA = (0.85, 0.1, 0.1, 1.0)
_FIXTURE_RGBA = (0.1, 0.3, 0.9, 1.0)


def _quaternion(matrix: np.ndarray) -> np.ndarray:
    quaternion = np.empty(4)
    mujoco.mju_mat2Quat(quaternion, np.ascontiguousarray(matrix).reshape(9))
    return quaternion


@dataclass(frozen=True)
class _Limits:
    """What the URDF says of an arm's joints that the kinematic model keeps apart."""

    lower: np.ndarray
    upper: np.ndarray
    max_velocity: np.ndarray


def _urdf_limits(path: str) -> _Limits:
    joints = [
        joint
        for joint in ElementTree.parse(path).getroot().iter("joint")
        if joint.get("type") == "revolute"
    ]
    limits = [joint.find("limit") for joint in joints]

    def each(key: str) -> np.ndarray:
        return np.array([float(limit.attrib[key]) for limit in limits if limit is not None])

    return _Limits(lower=each("lower"), upper=each("upper"), max_velocity=each("velocity"))


def _arm_model() -> mujoco.MjModel:
    """The arm's kinematic chain from the URDF, its fixed links kept (the TCP among them)."""
    text = open(arm_urdf()).read()  # noqa: SIM115 - read at once
    opening = text.index(">", text.index("<robot")) + 1
    compiler = '<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>'
    return mujoco.MjModel.from_xml_string(text[:opening] + compiler + text[opening:])


class MujocoArm:
    """One arm's kinematics on its base (x, y, yaw): FK, and IK towards a TCP pointing down."""

    def __init__(self, model: mujoco.MjModel, limits: _Limits):
        self.model, self.data = model, mujoco.MjData(model)
        self.tcp = model.body(TCP_BODY).id
        self.lower, self.upper, self.max_velocity = limits.lower, limits.upper, limits.max_velocity
        self.base_position = np.zeros(3)
        self.base_rotation = np.eye(3)
        self.place((0.0, 0.0, 0.0))

    def place(self, base_xy_yaw: tuple[float, float, float]) -> None:
        """Stand the base at (x, y, yaw) on the table, with the joints at HOME."""
        x, y, yaw = base_xy_yaw
        c, s = np.cos(yaw), np.sin(yaw)
        self.base_position = np.array([x, y, 0.0])
        self.base_rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.set_joints(HOME)

    def set_joints(self, joints: np.ndarray) -> None:
        self.joints = np.array(joints, dtype=float)
        self.data.qpos[:] = self.joints
        mujoco.mj_kinematics(self.model, self.data)
        self._pose: tuple[np.ndarray, np.ndarray] | None = None  # read once per joints

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the TCP."""
        if self._pose is None:
            local = self.data.xpos[self.tcp]
            rotation = self.data.xmat[self.tcp].reshape(3, 3)
            self._pose = (
                self.base_position + self.base_rotation @ local,
                self.base_rotation @ rotation,
            )
        return self._pose

    def tcp_position(self) -> np.ndarray:
        return self.tcp_pose()[0]

    def solve(self, position: np.ndarray, yaw: float, refinements: int = 4) -> IKResult:
        """Joints putting the TCP at `position` pointing down at `yaw`, from the current joints
        (damped least squares, clipped to the limits), and their FK error; the arm is left
        where it was. `refinements` multiplies the iterations, as PyBullet's arm refines."""
        seed = self.joints
        joints, error = self._reach(position, yaw, refinements)
        self.set_joints(seed)
        return IKResult(joints=joints, error_m=error)

    def step_towards(self, position: np.ndarray, yaw: float, max_step: np.ndarray) -> float:
        """Move the joints one tick towards `solve`'s solution, each by at most `max_step`
        (rad); the TCP's distance from `position` then."""
        seed = self.joints
        joints, error = self._reach(position, yaw)
        moved = seed + np.clip(joints - seed, -max_step, max_step)
        if not np.array_equal(moved, joints):
            self.set_joints(moved)
            error = float(np.linalg.norm(self.tcp_position() - position))
        return error

    def _reach(self, position: np.ndarray, yaw: float, refinements: int = 4):
        """IK from the current joints in the base's frame: the joints and their FK error; the
        arm is left at those joints."""
        target = self.base_rotation.T @ (np.asarray(position, dtype=float) - self.base_position)
        wanted = self.base_rotation.T @ downward_orientation(yaw)
        jacobian, error = np.zeros((6, 6)), np.zeros(6)  # (position; rotation) rows
        joints = self.joints.copy()
        for _ in range(_IK_ITERATIONS * max(1, refinements) // 4):
            self.set_joints(joints)
            rotation = self.data.xmat[self.tcp].reshape(3, 3)
            error[:3] = target - self.data.xpos[self.tcp]
            # The rotation taking the TCP's frame onto the wanted one, as a vector: half the sum
            # of the axes' cross products, the vee of M - M^T for M = wanted rotation^T.
            turn = wanted @ rotation.T
            error[3] = 0.5 * (turn[2, 1] - turn[1, 2])
            error[4] = 0.5 * (turn[0, 2] - turn[2, 0])
            error[5] = 0.5 * (turn[1, 0] - turn[0, 1])
            if math.sqrt(error[:3] @ error[:3]) < 1e-7 and math.sqrt(error[3:] @ error[3:]) < 1e-6:
                break
            mujoco.mj_comPos(self.model, self.data)  # the joints' axes, which the Jacobian reads
            mujoco.mj_jacBody(self.model, self.data, jacobian[:3], jacobian[3:], self.tcp)
            step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + _IK_DAMPING_MATRIX, error)
            joints = np.clip(joints + step, self.lower, self.upper)
        self.set_joints(joints)
        return joints, float(np.linalg.norm(self.tcp_position() - position))


class MujocoRope:
    """The rope's segments in a compiled scene: its nodes and their speed."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, config: RopeConfig):
        self.model, self.data, self.config = model, data, config
        self.bodies = np.array([model.body(f"segment_{k}").id for k in range(config.segments)])
        self._roots = model.body_rootid[self.bodies]
        self._end = np.array([config.segment_length_m, 0.0, 0.0])

    def nodes(self) -> np.ndarray:
        """The rope's nodes (N + 1, 3), root first; NaN once the physics blew up (MuJoCo then
        resets the state to the model's, which must not pass for a rope at rest)."""
        if any(self.data.warning[warning].number for warning in _BLOWN_UP):
            return np.full((len(self.bodies) + 1, 3), np.nan)
        xpos, xmat, last = self.data.xpos, self.data.xmat, self.bodies[-1]
        nodes = np.empty((len(self.bodies) + 1, 3))
        nodes[:-1] = xpos[self.bodies]
        nodes[-1] = xpos[last] + xmat[last].reshape(3, 3) @ self._end
        return nodes

    def nodes_and_speed(self) -> tuple[np.ndarray, float]:
        """The nodes, and the largest linear speed (m/s) of a segment's centre of mass (as
        PyBullet's scene reads its links'): the com-based velocity moved to it, as
        `mj_objectVelocity` moves it."""
        data, bodies = self.data, self.bodies
        spatial = data.cvel[bodies]  # (rotation, translation) at the subtree's centre of mass
        x, y, z = (data.xipos[bodies] - data.subtree_com[self._roots]).T
        a, b, c = spatial[:, :3].T
        # The translation less arm x rotation, the cross product written out (np.cross's own
        # set-up costs more than the product at 20 rows).
        vx = spatial[:, 3] - (y * c - z * b)
        vy = spatial[:, 4] - (z * a - x * c)
        vz = spatial[:, 5] - (x * b - y * a)
        return self.nodes(), float(np.sqrt((vx * vx + vy * vy + vz * vz).max()))


class MujocoScene:
    """One MuJoCo world and what is in it (see the module's docstring). Use as a context
    manager, or call `close`; the arms and the rope are there once `build` has placed them."""

    def __init__(self, config: SimConfig = SimConfig(), gui: bool = False):
        if gui:
            raise RuntimeError("Expected gui=False: the MuJoCo scene runs headless.")
        self.config = config
        arm_model, limits = _arm_model(), _urdf_limits(arm_urdf())
        self.root_arm, self.free_arm = MujocoArm(arm_model, limits), MujocoArm(arm_model, limits)
        self._standing: tuple[Cylinder, ...] | None = None
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._rope: MujocoRope | None = None
        self._renderer: MujocoRenderer | None = None  # made on the first frame

    def __enter__(self) -> MujocoScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def rope(self) -> MujocoRope:
        if self._rope is None:
            raise RuntimeError("Expected the scene built: `build` places the rope.")
        return self._rope

    def close(self) -> None:
        self._forget_renderer()
        self.model = self.data = self._rope = None

    def _forget_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def build(
        self,
        nodes: np.ndarray,
        root_pose: tuple[float, float, float],
        fixtures: tuple[Cylinder, ...] = (),
    ) -> None:
        """Set the world up for one trial: the rope on `nodes` (root first, on the table),
        the arms on the fixture placed at `root_pose` (x, y, theta0), and `fixtures`."""
        if self.model is None or fixtures != self._standing:
            self._forget_renderer()
            self.model = _spec(self.config, fixtures).compile()
            self.data = mujoco.MjData(self.model)
            self._rope = MujocoRope(self.model, self.data, self.config.rope)
            self._standing = fixtures
        model, data = self.model, self.data
        assert data is not None
        mujoco.mj_resetData(model, data)
        origin, rotation = root_frame(root_pose)
        arms = (
            (self.root_arm, self.config.root_arm_base),
            (self.free_arm, self.config.free_arm_base),
        )
        for arm, (x, y, yaw) in arms:
            bx, by = origin + rotation @ [x, y]
            arm.place((float(bx), float(by), root_pose[2] + yaw))
        data.qpos[:] = _rope_pose(nodes, self.config.rope)
        self._move_grippers()
        mujoco.mj_forward(model, data)

    def step(self) -> None:
        """Move the grippers to the arms' TCPs and advance the physics one time step."""
        assert self.model is not None and self.data is not None
        self._move_grippers()
        mujoco.mj_step(self.model, self.data)

    def hold(self, arm, node: int, rigid: bool) -> int:
        """Grasp rope `node` with `arm`'s gripper where they are now; the equality's id."""
        model, data = self.model, self.data
        assert model is not None and data is not None
        self._move_grippers()
        mujoco.mj_kinematics(model, data)
        index = ARM_NAMES.index("root" if arm is self.root_arm else "free")
        segments, length = self.config.rope.segments, self.config.rope.segment_length_m
        segment = min(node, segments - 1)
        kind = "weld" if rigid else "connect"
        equality = model.equality(f"{ARM_NAMES[index]}_{kind}_{segment}").id
        gripper, body = model.eq_obj1id[equality], model.eq_obj2id[equality]
        anchor = np.array([length if node == segments else 0.0, 0.0, 0.0])
        position_1, rotation_1 = data.xpos[gripper], data.xmat[gripper].reshape(3, 3)
        position_2, rotation_2 = data.xpos[body], data.xmat[body].reshape(3, 3)
        grasped = position_2 + rotation_2 @ anchor
        if rigid:  # the segment's pose in the gripper's frame, kept
            model.eq_data[equality, 0:3] = anchor
            model.eq_data[equality, 3:6] = rotation_1.T @ (position_2 - position_1)
            model.eq_data[equality, 6:10] = _quaternion(rotation_1.T @ rotation_2)
            model.eq_data[equality, 10] = 1.0
        else:  # the grasped point, on the gripper where it is now
            model.eq_data[equality, 0:3] = rotation_1.T @ (grasped - position_1)
            model.eq_data[equality, 3:6] = anchor
        data.eq_active[equality] = 1
        return int(equality)

    def let_go(self, hold: int) -> None:
        assert self.data is not None
        self.data.eq_active[hold] = 0

    def hold_force(self, hold: int) -> float:
        """The force (N) of the grasp `hold`'s constraint: the norm of its translational
        rows' forces."""
        data = self.data
        assert data is not None
        # The equality constraints' rows come first, `ne` of them, by equality.
        rows = np.flatnonzero(data.efc_id[: data.ne] == hold)[:3]
        return float(np.linalg.norm(data.efc_force[rows]))

    def camera_image(self, pose: camera.CameraPose) -> camera.DepthImage:
        """What a camera at `pose` sees now (MuJoCo's offscreen renderer)."""
        renderer = self._rendering()
        assert self.data is not None
        return renderer.image(self.data.qpos, pose)

    def snapshot(
        self,
        target: tuple[float, float, float],
        view: str = "top",
        width: int = 320,
        height: int = 240,
        distance: float | None = None,
    ) -> np.ndarray:
        """An RGB image of the scene around `target` (`sim.camera.view_pose`)."""
        pose = camera.view_pose(target, view, width, height, distance)
        renderer = self._rendering()
        assert self.data is not None
        return renderer.image(self.data.qpos, pose, labels=False).rgb

    def _rendering(self) -> MujocoRenderer:
        if self.data is None:
            raise RuntimeError("Expected the scene built: `build` places the rope.")
        if self._renderer is None:
            arms = dict(zip(ARM_NAMES, (self.root_arm, self.free_arm), strict=True))
            spec = _spec(self.config, self._standing or ())
            self._renderer = MujocoRenderer(
                spec, arms, self.config.rope.segments, len(self._standing or ())
            )
        return self._renderer

    def _move_grippers(self) -> None:
        assert self.data is not None
        for index, arm in enumerate((self.root_arm, self.free_arm)):
            position, rotation = arm.tcp_pose()
            self.data.mocap_pos[index] = position
            self.data.mocap_quat[index] = _quaternion(rotation)


def _rope_pose(nodes: np.ndarray, rope: RopeConfig) -> np.ndarray:
    """The rope's qpos lying at rest on `nodes` (N + 1, 2 at its radius above the table, or 3):
    the first segment's free joint, then each ball joint's rotation from its parent."""
    nodes = np.asarray(nodes, dtype=float)
    if nodes.shape[1] == 2:
        nodes = np.column_stack([nodes, np.full(len(nodes), rope.radius_m)])
    steps = np.diff(nodes, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    if not np.allclose(lengths, rope.segment_length_m, atol=1e-6):
        raise ValueError(
            f"Expected `nodes` spaced by {rope.segment_length_m} m, got segment lengths from "
            f"{lengths.min():.6f} to {lengths.max():.6f} m."
        )
    frames = frames_along(steps / lengths[:, None])
    qpos = [nodes[0], _quaternion(frames[0])]
    for parent, child in zip(frames[:-1], frames[1:], strict=True):
        qpos.append(_quaternion(parent.T @ child))
    return np.concatenate(qpos)


def _spec(config: SimConfig, fixtures: tuple[Cylinder, ...]) -> mujoco.MjSpec:
    """The world: the table's plane, the rope, a gripper body per arm with the equalities of
    its grasps (inactive), and the fixtures."""
    rope = config.rope
    spec = mujoco.MjSpec()
    spec.option.timestep = config.time_step_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81]
    world = spec.worldbody
    friction = [rope.lateral_friction, 0.005, 0.0001]
    world.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2.0, 2.0, 0.01],
        friction=friction,
        contype=_WORLD,
        conaffinity=_ROPE,
        rgba=_TABLE_RGBA,
    )
    for fixture in fixtures:
        world.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[fixture.x_m, fixture.y_m, fixture.height_m / 2],
            size=[fixture.radius_m, fixture.height_m / 2, 0.0],
            friction=friction,
            contype=_WORLD,
            conaffinity=_ROPE,
            rgba=_FIXTURE_RGBA,
        )
    shape = (
        mujoco.mjtGeom.mjGEOM_CAPSULE if rope.shape == "capsule" else mujoco.mjtGeom.mjGEOM_CYLINDER
    )
    length = rope.segment_length_m
    # As PyBullet's scene sets it: a cylinder's transverse inertia, isotropic, scaled.
    inertia = rope.inertia_scale * rope.segment_mass_kg * (3 * rope.radius_m**2 + length**2) / 12
    parent = world
    for k in range(rope.segments):
        body = parent.add_body(
            name=f"segment_{k}",
            pos=[0.0, 0.0, 0.0] if k == 0 else [length, 0.0, 0.0],
            explicitinertial=True,
            mass=rope.segment_mass_kg,
            ipos=[length / 2, 0.0, 0.0],
            inertia=[inertia] * 3,
        )
        if k == 0:
            body.add_freejoint()
        else:
            body.add_joint(type=mujoco.mjtJoint.mjJNT_BALL, damping=rope.joint_damping)
        body.add_geom(
            type=shape,
            fromto=[0.0, 0.0, 0.0, length, 0.0, 0.0],
            size=[rope.radius_m, 0.0, 0.0],
            friction=friction,
            contype=_ROPE,
            conaffinity=_WORLD | (_ROPE if rope.self_collision else 0),
            rgba=_ROPE_RGBA,
        )
        parent = body
    for arm in ARM_NAMES:
        world.add_body(name=f"{arm}_gripper", mocap=True)
        for k in range(rope.segments):
            for kind in (mujoco.mjtEq.mjEQ_WELD, mujoco.mjtEq.mjEQ_CONNECT):
                name = "weld" if kind == mujoco.mjtEq.mjEQ_WELD else "connect"
                equality = spec.add_equality(
                    type=kind,
                    name=f"{arm}_{name}_{k}",
                    name1=f"{arm}_gripper",
                    name2=f"segment_{k}",
                    objtype=mujoco.mjtObj.mjOBJ_BODY,
                )
                equality.active = False
    return spec
