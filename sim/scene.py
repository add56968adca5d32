"""The dual-arm rope scene: one PyBullet client owning a table, two arms, the rope and fixtures.

The first trial loads the world; every later one removes the grasp constraints, places the
arms and the rope anew and stands its fixtures (keeping them when they are the same), which
costs about 1.5 ms against seconds of simulated motion. Placing the rope also drops its contact
points, which a step remembers, and every trial goes through the same placing, the first too:
so a trial is bit-identical whether it runs first or after others, in this process or a fresh
one (tested). A world whose rope went non-finite is loaded again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from tsmrpm_bench.assets import table_urdf
from tsmrpm_bench.sim import camera, render
from tsmrpm_bench.sim.arm import Arm
from tsmrpm_bench.sim.config import PYBULLET_MAX_SEGMENTS, SimConfig
from tsmrpm_bench.sim.fixtures import add_fixture
from tsmrpm_bench.sim.records import Cylinder, root_frame
from tsmrpm_bench.sim.rope import Rope


@dataclass(frozen=True)
class _World:
    """What a load puts in the client and every trial uses."""

    table: int
    root_arm: Arm
    free_arm: Arm
    rope: Rope


class Scene:
    """One PyBullet client (DIRECT by default) and what is in it.

    Use as a context manager, or call `close`. The arms and the rope are there once
    `build` has loaded the world.
    """

    def __init__(self, config: SimConfig = SimConfig(), gui: bool = False):
        if config.rope.segments > PYBULLET_MAX_SEGMENTS:
            raise ValueError(
                f"Expected a rope of at most {PYBULLET_MAX_SEGMENTS} segments, got "
                f"{config.rope.segments}: PyBullet's multibody state holds no more "
                "(sim.config.PYBULLET_MAX_SEGMENTS)."
            )
        self.config = config
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self._world: _World | None = None
        self.fixtures: list[int] = []
        self._standing: tuple[Cylinder, ...] = ()  # what the bodies in `fixtures` stand for

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def rope(self) -> Rope:
        return self._loaded().rope

    @property
    def root_arm(self) -> Arm:
        return self._loaded().root_arm

    @property
    def free_arm(self) -> Arm:
        return self._loaded().free_arm

    def _loaded(self) -> _World:
        if self._world is None:
            raise RuntimeError("Expected the scene built: `build` loads the arms and the rope.")
        return self._world

    def close(self) -> None:
        if self.client >= 0:
            p.disconnect(self.client)
            self.client = -1

    def build(
        self,
        nodes: np.ndarray,
        root_pose: tuple[float, float, float],
        fixtures: tuple[Cylinder, ...] = (),
    ) -> None:
        """Set the world up for one trial: the rope on `nodes` (root first, on the table), the
        arms on the fixture placed at `root_pose` (x, y, theta0), and `fixtures`."""
        client, config = self.client, self.config
        # A rope that went non-finite leaves the world changed even once a new rope is placed
        # (measured: the next trial's rows differ); only a reload clears that.
        if self._world is None or not np.isfinite(self._world.rope.nodes()).all():
            self._world = self._load()
        for index in reversed(range(p.getNumConstraints(physicsClientId=client))):
            constraint = p.getConstraintUniqueId(index, physicsClientId=client)
            p.removeConstraint(constraint, physicsClientId=client)  # the last trial's grasps
        origin, rotation = root_frame(root_pose)
        arms = (self.root_arm, config.root_arm_base), (self.free_arm, config.free_arm_base)
        for arm, (x, y, yaw) in arms:
            bx, by = origin + rotation @ [x, y]
            arm.place((bx, by, root_pose[2] + yaw))
        if fixtures != self._standing:
            for body in self.fixtures:
                p.removeBody(body, physicsClientId=client)
            self.fixtures = [add_fixture(client, fixture) for fixture in fixtures]
            self._standing = fixtures
        self.rope.place(nodes)

    def _load(self) -> _World:
        """The world's settings and what every trial has: the table, the two arms, the rope."""
        client, config = self.client, self.config
        p.resetSimulation(physicsClientId=client)
        p.setPhysicsEngineParameter(
            fixedTimeStep=config.time_step_s,
            numSolverIterations=config.solver_iterations,
            solverResidualThreshold=config.solver_residual_threshold,
            deterministicOverlappingPairs=1,
            physicsClientId=client,
        )
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        # The table collides as a plane and is drawn by its own visual box (assets/table).
        table = p.loadURDF(table_urdf(), useFixedBase=True, physicsClientId=client)
        root_arm, free_arm = Arm(client, (0.0, 0.0, 0.0)), Arm(client, (0.0, 0.0, 0.0))
        self.fixtures, self._standing = [], ()
        return _World(table, root_arm, free_arm, Rope.create(client, config.rope))

    def camera_image(self, pose: camera.CameraPose) -> camera.DepthImage:
        """What a camera at `pose` sees now (TinyRenderer)."""
        world = self._loaded()
        shows = {world.table: camera.TABLE, world.rope.body: camera.ROPE}
        shows |= {world.root_arm.body: camera.ARM, world.free_arm.body: camera.ARM}
        shows |= {body: camera.FIXTURE for body in self.fixtures}
        return render.camera_image(self.client, pose, shows, world.rope.body)

    def snapshot(
        self,
        target: tuple[float, float, float],
        view: str = "top",
        width: int = 320,
        height: int = 240,
        distance: float | None = None,
    ):
        """An RGB image of the scene around `target` (`sim.camera.view_pose` says which views)."""
        return render.snapshot(self.client, target, view, width, height, distance)

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.client)

    def hold(self, arm: Arm, node: int, rigid: bool) -> int:
        """Constrain `arm`'s TCP to rope `node` where they are now, rigidly (position and
        direction) or at a point, force-limited; the constraint's id."""
        client, rope = self.client, self.rope
        segments = rope.config.segments
        half = rope.config.segment_length_m / 2
        # Node k starts segment k (link k - 1; the base for k = 0); the last node ends the last one.
        link = min(node, segments - 1) - 1
        offset = [half if node == segments else -half, 0.0, 0.0]
        if link < 0:
            com_orientation = p.getBasePositionAndOrientation(rope.body, physicsClientId=client)[1]
        else:
            com_orientation = p.getLinkState(rope.body, link, physicsClientId=client)[1]
        tcp_orientation = p.getLinkState(
            arm.body, arm.tcp, computeForwardKinematics=True, physicsClientId=client
        )[5]
        relative = p.multiplyTransforms(
            [0, 0, 0], p.invertTransform([0, 0, 0], com_orientation)[1], [0, 0, 0], tcp_orientation
        )[1]
        constraint = p.createConstraint(
            arm.body,
            arm.tcp,
            rope.body,
            link,
            p.JOINT_FIXED if rigid else p.JOINT_POINT2POINT,
            [0, 0, 0],
            parentFramePosition=[0, 0, 0],
            childFramePosition=offset,
            parentFrameOrientation=[0, 0, 0, 1],
            childFrameOrientation=relative,
            physicsClientId=client,
        )
        p.changeConstraint(
            constraint, maxForce=self.config.grasp_max_force_n, physicsClientId=client
        )
        return constraint

    def let_go(self, hold: int) -> None:
        """Remove the grasp `hold` (from `hold`)."""
        p.removeConstraint(hold, physicsClientId=self.client)

    def hold_force(self, hold: int) -> float:
        """The force (N) the grasp `hold` exerts now."""
        return float(np.linalg.norm(p.getConstraintState(hold, physicsClientId=self.client)[:3]))
