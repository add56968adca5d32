"""The dual-arm rope scene: one PyBullet client owning a table, two arms, the rope and fixtures.

Every trial rebuilds the world (`resetSimulation`, then the same loads in the same order):
it costs about 20 ms against seconds of simulated motion, leaves no constraint, motor target
or velocity behind, and makes a trial bit-identical whether it runs first or after others, in
this process or a fresh one.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from tsmrpm_bench.assets import table_urdf
from tsmrpm_bench.sim.arm import Arm
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.fixtures import Cylinder
from tsmrpm_bench.sim.rope import Rope


def root_frame(root_pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Origin (2,) and rotation (2, 2) of the frame at P0 with x along theta0."""
    x, y, heading = root_pose
    c, s = np.cos(heading), np.sin(heading)
    return np.array([x, y]), np.array([[c, -s], [s, c]])


class Scene:
    """One PyBullet client (DIRECT by default) and what is in it.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, config: SimConfig = SimConfig(), gui: bool = False):
        self.config = config
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self.rope: Rope | None = None
        self.root_arm: Arm | None = None
        self.free_arm: Arm | None = None
        self.fixtures: list[int] = []

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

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
        """Rebuild the world for one trial: the rope on `nodes` (root first, on the table),
        the arms on the fixture placed at `root_pose` (x, y, theta0), and `fixtures`."""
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
        p.loadURDF(table_urdf(), useFixedBase=True, physicsClientId=client)
        origin, rotation = root_frame(root_pose)
        arms = []
        for x, y, yaw in (config.root_arm_base, config.free_arm_base):
            bx, by = origin + rotation @ [x, y]
            arms.append(Arm(client, (bx, by, root_pose[2] + yaw)))
        self.root_arm, self.free_arm = arms
        self.fixtures = [fixture.add(client) for fixture in fixtures]
        self.rope = Rope.create(client, config.rope)
        self.rope.place(nodes)

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.client)
