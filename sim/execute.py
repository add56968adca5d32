"""Executing steps: grasp and release the rope, track the arms' waypoints by IK, sever if pulled.

A trial is one or more `Step` in one scene: `Run` builds the scene,
lets the rope settle, then performs the steps one at a time, so that the caller may observe the
rope between them. A rigid grasp clamps a node (position and direction of its segment, as the
root arm holds the root); a point grasp holds a node and lets the rope turn. Both are
force-limited. The rope severs, as in Fig. 7 of the paper, when the two grippers that hold it
are pulled farther apart than the rope is long (plus `sever_tolerance_m`) or when a point
grasp's force exceeds the rope's `tensile_limit_n`: that grasp lets go and the arms stop, and
no later step runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from tsmrpm_bench.sim.engine import Arm, Scene
from tsmrpm_bench.sim.records import Cylinder, Execution, Grasp, Motion, Step, StepRecord

# Extra ticks allowed at a waypoint for the arm to catch up before it counts as unreachable.
_CATCH_UP_TICKS = 240
_SEGMENT_TOLERANCE_M = 1e-3
# IK refinements allowed for a grasp that the usual few miss (tracking ticks converge by
# repetition; a grasp has one chance).
_GRASP_REFINEMENTS = 50


class Run:
    """One trial's execution in `scene`: `start` builds it, `perform` runs a step,
    `result` says how it went. The rope may be observed between steps (`nodes`)."""

    def __init__(self, scene: Scene, on_tick: Callable[[], None] | None = None):
        self.scene = scene
        self.on_tick = on_tick
        self.distances: list[float] = []
        self.ik_error = 0.0
        self.step_index = -1
        self.severed_step = self.severed_frame = -1
        self.severed_time = float("nan")
        self.holds: dict[str, tuple[Any, bool, int]] = {}  # arm -> (the scene's hold, rigid, node)
        self.records: list[StepRecord] = []
        # The current step's frames: the rope and each moving arm's pose at each waypoint.
        self.frames: list[tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]] = []
        self.nodes_now = np.empty((scene.config.rope.segments + 1, 3))
        self.settle_ticks = int(round(scene.config.settle_s / scene.config.time_step_s))
        self.end_settle_ticks = self.settle_ticks  # after the current step's motions
        self.finished: Execution | None = None
        # The current step's motions, moving arms and where their tracking stands.
        self.motions: list[Motion] = []
        self.moving: list[Arm] = []
        self.current: list[np.ndarray] = []
        self.current_yaw: list[float] = []

    @classmethod
    def start(
        cls,
        scene: Scene,
        nodes: np.ndarray,
        root_pose: tuple[float, float, float],
        fixtures: tuple[Cylinder, ...] = (),
        on_tick: Callable[[], None] | None = None,
    ) -> Run:
        """Build `scene` with the rope on `nodes` (N + 1, 2), root first, the arms' fixture at
        `root_pose` (x, y, theta0) and `fixtures`, and let the rope come to rest."""
        scene.build(nodes, root_pose, fixtures)
        run = cls(scene, on_tick)
        for _ in range(run.settle_ticks):  # the rope comes to rest on the table before a grasp
            scene.step()
            if on_tick is not None:
                on_tick()
        return run

    @property
    def severed(self) -> bool:
        return self.severed_step >= 0

    def held_nodes(self) -> dict[str, int]:
        """The node each arm holds now, by arm."""
        return {arm: node for arm, (_, _, node) in self.holds.items()}

    def nodes(self) -> np.ndarray:
        """The rope's nodes (N + 1, 3) now."""
        return self.scene.rope.nodes()

    def perform(self, step: Step) -> Execution | None:
        """Perform `step`; the run's outcome if it ended in it (a failure or a severed rope),
        else None, and the next step may follow."""
        if (ended := self.begin_step(step)) is not None:
            return ended
        frames = step.frames
        for frame in range(frames):
            if self.severed:
                break  # the outcome is decided; the arms stop
            targets = [motion.waypoints[frame] for motion in self.motions]
            yaws = [motion.yaws[frame] for motion in self.motions]
            if (ended := self.reach(frame, targets, yaws)) is not None:
                return ended
        return self.end_step(max(frames - 1, 0))

    # A step one waypoint at a time (as `perform` runs it, and the Gymnasium environments):
    # `begin_step`, then `reach` for each frame, then `end_step`.

    def begin_step(self, step: Step) -> Execution | None:
        """Start `step`: its releases and grasps, then the rope settles; the run's outcome if
        it ended there. Its motions' first yaws are where the arms' tracking starts; their
        waypoints are reached by `reach`."""
        if self.finished is not None:
            raise RuntimeError("Expected no step after the run ended.")
        self.step_index += 1
        self.frames = []
        start = self.scene.rope.nodes()
        segments = self.scene.config.rope.segments
        for grasp in step.grasps:
            if not 0 <= grasp.node <= segments:
                raise ValueError(f"Expected a grasp's node in [0, {segments}], got {grasp.node}.")
        motions = [_checked_motion(motion, start) for motion in step.motions]
        for arm in step.releases:
            self.release(arm)
        if message := self.grasp(start, step.grasps):
            return self.end("unreachable", message)
        self.motions = motions
        self.moving = [self.arm(motion.arm) for motion in motions]
        self.current = [arm.tcp_position() for arm in self.moving]
        self.current_yaw = [float(motion.yaws[0]) for motion in motions]
        self.end_settle_ticks = self.settle_ticks
        if step.settle_s is not None:
            self.end_settle_ticks = int(round(step.settle_s / self.scene.config.time_step_s))
        for _ in range(self.settle_ticks):
            if message := self.tick(0):
                return self.end("sim_error", message)
        return None

    def end(self, status: str, error: str = "") -> Execution:
        self.records.append(self._record())
        self.finished = self.result(status, error)
        return self.finished

    def result(self, status: str = "ok", error: str = "") -> Execution:
        """The outcome so far (the run's own if it has ended)."""
        if self.finished is not None:
            return self.finished
        distances = np.asarray(self.distances)
        max_distance = float(distances.max()) if len(distances) else 0.0
        return Execution(
            status=status,
            error=error,
            final_nodes=self.scene.rope.nodes(),
            gripper_distances=distances,
            max_executed_distance_m=max_distance,
            overstretched=self.scene.config.rope.is_overstretched(max_distance),
            severed=self.severed,
            severed_step=self.severed_step,
            severed_frame=self.severed_frame,
            severed_time_s=self.severed_time,
            ik_max_error_m=self.ik_error,
            steps=len(self.distances),
            step_records=tuple(self.records),
        )

    def _record(self) -> StepRecord:
        rope = self.scene.rope.nodes()
        if not self.frames:
            empty = np.empty((0, *rope.shape))
            return StepRecord(empty, np.empty((0, 0, 3)), np.empty((0, 0, 3, 3)), rope)
        nodes = np.array([nodes for nodes, _ in self.frames])
        poses = [pose for _, pose in self.frames]  # per frame: per moving arm
        positions = np.array([[position for position, _ in frame] for frame in poses])
        rotations = np.array([[rotation for _, rotation in frame] for frame in poses])
        return StepRecord(nodes, positions.swapaxes(0, 1), rotations.swapaxes(0, 1), rope)

    def arm(self, name: str) -> Arm:
        return self.scene.root_arm if name == "root" else self.scene.free_arm

    def release(self, arm: str) -> None:
        """`arm` lets go of the rope, if it holds it."""
        if arm in self.holds:
            self.scene.let_go(self.holds.pop(arm)[0])

    def grasp(self, nodes: np.ndarray, grasps: Sequence[Grasp]) -> str | None:
        """Bring each arm's TCP onto its node and grasp; an error message if one is out of
        reach. Every arm is placed before any grasp closes."""
        config = self.scene.config
        for grasp in grasps:
            arm, position = self.arm(grasp.arm), nodes[grasp.node]
            solution = arm.solve(position, grasp.yaw)
            if solution.error_m > config.ik_tolerance_m:
                # From HOME the damped least squares can stall a few mm short; refine further.
                solution = arm.solve(position, grasp.yaw, refinements=_GRASP_REFINEMENTS)
            arm.set_joints(solution.joints)
            self.ik_error = max(self.ik_error, solution.error_m)
            if solution.error_m > config.ik_tolerance_m:
                return f"grasp at {np.round(position, 3)} missed by {solution.error_m:.4f} m"
        for grasp in grasps:
            self.release(grasp.arm)
            held = self.scene.hold(self.arm(grasp.arm), grasp.node, rigid=grasp.rigid)
            self.holds[grasp.arm] = (held, grasp.rigid, grasp.node)
        return None

    def reach(self, frame: int, targets: list[np.ndarray], yaws: list[float]) -> Execution | None:
        """Track the moving arms in straight lines to their waypoints `targets` (3,) at
        `yaws`, frame `frame` of the step; the run's outcome if it failed. A rope that severs
        on the way stops the arms (`severed`)."""
        config = self.scene.config
        step_length = config.max_tcp_speed_m_s * config.time_step_s
        turns = [
            np.angle(np.exp(1j * (yaw - current)))
            for yaw, current in zip(yaws, self.current_yaw, strict=True)
        ]
        distance = max(
            np.linalg.norm(target - here)
            for target, here in zip(targets, self.current, strict=True)
        )
        ticks = max(1, int(np.ceil(distance / step_length)))
        for k in range(1, ticks + 1 + _CATCH_UP_TICKS):
            fraction = min(k / ticks, 1.0)
            errors = [
                self.track(arm, here + fraction * (target - here), yaw + fraction * turn)
                for arm, here, target, yaw, turn in zip(
                    self.moving, self.current, targets, self.current_yaw, turns, strict=True
                )
            ]
            if message := self.tick(frame):
                return self.end("sim_error", message)
            if self.severed or (k >= ticks and max(errors) <= config.ik_tolerance_m):
                break
        else:
            worst = int(np.argmax(errors))
            return self.end(
                "unreachable",
                f"waypoint {frame} at {np.round(targets[worst], 3)} missed by "
                f"{errors[worst]:.4f} m",
            )
        self.current = targets
        self.current_yaw = [yaw + turn for yaw, turn in zip(self.current_yaw, turns, strict=True)]
        if not self.severed:
            self.frames.append((self.nodes_now.copy(), [arm.tcp_pose() for arm in self.moving]))
        return None

    def end_step(self, last_frame: int) -> Execution | None:
        """End the step whose last frame was `last_frame`: the rope settles; the run's
        outcome if it ended (a failure or a severed rope), else None. It settles the step's
        `settle_s` where it gives one."""
        for _ in range(self.end_settle_ticks):
            if message := self.tick(last_frame):
                return self.end("sim_error", message)
        self.records.append(self._record())
        if self.severed:
            self.finished = self.result("ok")
            return self.finished
        return None

    def tick(self, frame: int) -> str | None:
        """Step the physics once; check health and stretch. Returns an error or None."""
        scene, config = self.scene, self.scene.config
        scene.step()
        if self.on_tick is not None:
            self.on_tick()
        distance = float(
            np.linalg.norm(scene.free_arm.tcp_position() - scene.root_arm.tcp_position())
        )
        self.distances.append(distance)
        nodes, speed = scene.rope.nodes_and_speed()
        self.nodes_now = nodes
        if not np.all(np.isfinite(nodes)):
            return "rope state is not finite"
        lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        length_error = np.abs(lengths - config.rope.segment_length_m).max()
        if length_error > _SEGMENT_TOLERANCE_M:
            return f"segment length off by {length_error:.4f} m"
        if speed > config.max_speed_m_s:
            return f"rope speed above {config.max_speed_m_s} m/s"
        too_far = (
            len(self.holds) == 2 and distance > config.rope.length_m + config.sever_tolerance_m
        )
        for arm, (held, rigid, _) in list(self.holds.items()):
            if rigid:
                continue
            force = scene.hold_force(held)
            if too_far or force > config.tensile_limit_n:
                self.release(arm)
                self.severed_step, self.severed_frame = self.step_index, frame
                self.severed_time = len(self.distances) * config.time_step_s
                break
        return None

    def track(self, arm: Arm, target: np.ndarray, yaw: float) -> float:
        """Move `arm` one tick towards (target, yaw) within its joint speed limits; FK error."""
        error = arm.step_towards(target, yaw, arm.max_velocity * self.scene.config.time_step_s)
        self.ik_error = max(self.ik_error, error)
        return error


def execute_steps(
    scene: Scene,
    nodes: np.ndarray,
    root_pose: tuple[float, float, float],
    steps: Sequence[Step],
    fixtures: tuple[Cylinder, ...] = (),
    on_tick: Callable[[], None] | None = None,
) -> Execution:
    """Run `steps` from a fresh build of `scene` (see `Run.start`), stopping at the
    first that fails or severs the rope."""
    run = Run.start(scene, nodes, root_pose, fixtures, on_tick)
    for step in steps:
        if (ended := run.perform(step)) is not None:
            return ended
    return run.result()


def execute(
    scene: Scene,
    nodes: np.ndarray,
    root_pose: tuple[float, float, float],
    grasp_index: int,
    waypoints: np.ndarray,
    yaws: np.ndarray | None = None,
    fixtures: tuple[Cylinder, ...] = (),
    on_tick: Callable[[], None] | None = None,
) -> Execution:
    """Run the paper's one step from a fresh build of `scene`: the root arm clamps node 0, the
    free arm grasps `grasp_index` and follows `waypoints`.

    Parameters
    ----------
    nodes : (N + 1, 2) array
        The test rope on the table, root first.
    root_pose : (x, y, theta0)
        Where the root lies and heads; the arms' fixture is placed from it.
    grasp_index : int
        The node the free arm grasps, 1 <= grasp_index <= N.
    waypoints : (T, 2) or (T, 3) array
        The free gripper's positions; planar ones move at the rope's height.
    yaws : (T,) array, optional
        The free gripper's yaw about the vertical at each waypoint (default: that of the
        rope's segment at the grasp node as it lies after settling, held).
    fixtures : tuple of Cylinder, optional
        Static fixtures the task stands in the scene (e.g. the winding task's shaft).
    on_tick : callable, optional
        Called after every physics step (e.g. to render frames of a replay).
    """
    waypoints = _checked_waypoints(waypoints)
    if yaws is not None and np.shape(yaws) != (len(waypoints),):
        raise ValueError(
            f"Expected `yaws` to have shape ({len(waypoints)},), got {np.shape(yaws)}."
        )
    segments = scene.config.rope.segments
    if not 0 < grasp_index <= segments:
        raise ValueError(f"Expected `grasp_index` in [1, {segments}], got {grasp_index}.")
    run = Run.start(scene, nodes, root_pose, fixtures, on_tick)
    if yaws is None:
        start = run.nodes()
        segment = min(grasp_index, len(start) - 2)
        heading = start[segment + 1] - start[segment]
        yaws = np.full(len(waypoints), np.arctan2(heading[1], heading[0]))
    yaws = np.asarray(yaws, dtype=float)
    step = Step(
        grasps=(Grasp("root", 0, root_pose[2], rigid=True), Grasp("free", grasp_index, yaws[0])),
        motions=(Motion("free", waypoints, yaws),),
    )
    return run.perform(step) or run.result()


def _checked_motion(motion: Motion, start: np.ndarray) -> Motion:
    """`motion` with finite (T, 3) waypoints (planar ones at the height of the rope's root)
    and (T,) yaws; ValueError naming what is wrong."""
    waypoints = _checked_waypoints(motion.waypoints)
    yaws = np.asarray(motion.yaws, dtype=float)
    if yaws.shape != (len(waypoints),) or not np.all(np.isfinite(yaws)):
        raise ValueError(
            f"Expected `yaws` to have shape ({len(waypoints)},) and finite values, got "
            f"{np.shape(motion.yaws)}."
        )
    if waypoints.shape[1] == 2:
        waypoints = np.column_stack([waypoints, np.full(len(waypoints), start[0, 2])])
    return Motion(motion.arm, waypoints, yaws)


def _checked_waypoints(waypoints) -> np.ndarray:
    """`waypoints` as a finite (T, 2) or (T, 3) float array; ValueError naming what is wrong."""
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[1] not in (2, 3) or len(waypoints) < 1:
        raise ValueError(
            f"Expected `waypoints` to have shape (T, 2) or (T, 3), got {waypoints.shape}."
        )
    if not np.all(np.isfinite(waypoints)):
        raise ValueError("Expected `waypoints` to contain only finite values.")
    return waypoints
