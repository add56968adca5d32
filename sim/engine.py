"""What a trial needs of a physics engine's scene, whichever engine builds it
(`tsmrpm_bench.engines`): the protocol `sim.execute.Run` drives. PyBullet's scene
(`sim.scene.Scene`) implements it."""

from __future__ import annotations

from typing import Any, Protocol

from tsmrpm_bench.sim.config import SimConfig


class Arm(Protocol):
    """What a run needs of an arm: IK to a TCP position with the gripper pointing down at a
    yaw, joint-space tracking within its speed limits, and its TCP's pose."""

    max_velocity: Any  # (6,) joint speed limits (rad/s)

    def solve(self, position: Any, yaw: float, refinements: int = 4) -> Any:
        """IK: joints placing the TCP at `position` (3,), pointing down at `yaw`, and the
        error (m) they leave (`error_m`, `joints`)."""

    def set_joints(self, joints: Any) -> None:
        """Put the arm at `joints` at once (a grasp's approach), its controllers holding them."""

    def step_towards(self, position: Any, yaw: float, max_step: Any) -> float:
        """One tick of tracking towards (position, yaw), each joint moving at most `max_step`;
        the TCP's error (m) from the target."""

    def tcp_position(self) -> Any: ...

    def tcp_pose(self) -> tuple[Any, Any]:
        """The TCP's position (3,) and rotation matrix (3, 3)."""


class Scene(Protocol):
    """What a trial needs of an engine's scene (PyBullet's: `sim.scene.Scene`)."""

    config: SimConfig

    def build(self, nodes: Any, root_pose: Any, fixtures: Any = ()) -> None:
        """Load the world on the first call; place the arms at home, the rope lying at
        `nodes` held by nothing, and stand `fixtures`."""

    def step(self) -> None:
        """Advance the physics by one `config.time_step_s`."""

    @property
    def rope(self) -> Any:
        """The rope: its nodes, bodies and grasp points."""

    @property
    def root_arm(self) -> Any: ...

    @property
    def free_arm(self) -> Any: ...

    def hold(self, arm: Any, node: int, rigid: bool) -> Any:
        """Grasp rope `node` with `arm`'s TCP where they are now, rigidly (position and the
        segment's direction) or at a point, force-limited (`config.grasp_max_force_n`); a
        handle of the grasp."""

    def let_go(self, hold: Any) -> None:
        """End the grasp `hold`."""

    def hold_force(self, hold: Any) -> float:
        """The force (N) the grasp `hold` exerts now (a point grasp severs above the rope's
        `tensile_limit_n`)."""

    def camera_image(self, pose: Any) -> Any:
        """What a camera at `pose` (`sim.camera.CameraPose`) sees now: a
        `sim.camera.DepthImage`, headless."""

    def snapshot(
        self,
        target: Any,
        view: str = "top",
        width: int = 320,
        height: int = 240,
        distance: float | None = None,
    ) -> Any:
        """An RGB image (height, width, 3) of the scene around `target`, from above or in
        perspective (`sim.camera.VIEWS`), `distance` metres away (`sim.camera.view_pose`)."""

    def close(self) -> None: ...

    def __enter__(self) -> Scene: ...

    def __exit__(self, *exc: object) -> None: ...
