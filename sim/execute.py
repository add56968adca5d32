"""Executing a plan: grasp the rope, track the free gripper's waypoints by IK, sever if pulled.

The root arm clamps node 0 (a fixed constraint: position and direction of the root segment);
the free arm holds the grasp node by a point constraint. Both constraints are force-limited.
The rope severs, as in Fig. 7 of the paper, when the grippers are pulled farther apart than
the rope is long (plus `sever_tolerance_m`) or when the free grasp's force exceeds the
rope's `tensile_limit_n`: the free grasp lets go and the arm stops.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pybullet as p
from tsmrpm_bench.sim.arm import Arm
from tsmrpm_bench.sim.fixtures import Cylinder
from tsmrpm_bench.sim.scene import Scene

# Extra ticks allowed at a waypoint for the arm to catch up before it counts as unreachable.
_CATCH_UP_TICKS = 240
_SEGMENT_TOLERANCE_M = 1e-3
# IK refinements allowed for a grasp that the usual few miss (tracking ticks converge by
# repetition; a grasp has one chance).
_GRASP_REFINEMENTS = 50


@dataclass(frozen=True)
class Execution:
    """Outcome of :func:`execute`.

    Attributes
    ----------
    status : str
        "ok" (a severed rope is an outcome, not a failure), "unreachable" or "sim_error".
    error : str
        Why, when status is not "ok".
    final_nodes : (N + 1, 3) array
        The rope at the end.
    gripper_distances : (steps,) array
        Distance between the two TCPs at every tick.
    max_executed_distance_m : float
        The largest of them.
    overstretched : bool
        Whether it exceeded the rope's length (the paper's criterion, as executed).
    severed : bool
        Whether the rope severed.
    severed_frame : int
        The waypoint being approached when it severed (-1 if it did not).
    severed_time_s : float
        Simulated time of severing (nan if it did not).
    ik_max_error_m : float
        Largest distance between a gripper's target and its TCP by FK, over all ticks.
    steps : int
        Physics steps simulated.
    frame_nodes : (k, N + 1, 3) array
        The rope when the free gripper reached each of the first k waypoints (k < T when the
        run stopped early or the rope severed).
    frame_tcp_positions : (k, 3) array
        The free TCP at those moments.
    frame_tcp_rotations : (k, 3, 3) array
        Its orientation then.
    """

    status: str
    error: str
    final_nodes: np.ndarray
    gripper_distances: np.ndarray
    max_executed_distance_m: float
    overstretched: bool
    severed: bool
    severed_frame: int
    severed_time_s: float
    ik_max_error_m: float
    steps: int
    frame_nodes: np.ndarray
    frame_tcp_positions: np.ndarray
    frame_tcp_rotations: np.ndarray


class _Run:
    """The mutable state of one execution in a freshly built scene."""

    def __init__(self, scene: Scene, on_tick: Callable[[], None] | None = None):
        self.scene = scene
        self.on_tick = on_tick
        self.distances: list[float] = []
        self.ik_error = 0.0
        self.severed_frame = -1
        self.severed_time = float("nan")
        self.free_grasp: int | None = None
        self.root_tcp = np.zeros(3)
        self.frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.nodes = np.empty((scene.config.rope.segments + 1, 3))
        self.settle_ticks = int(round(scene.config.settle_s / scene.config.time_step_s))

    @property
    def steps(self) -> int:
        return len(self.distances)

    def result(self, status: str, error: str = "") -> Execution:
        distances = np.asarray(self.distances)
        max_distance = float(distances.max()) if len(distances) else 0.0
        nodes = np.empty((0, *self.nodes.shape))
        positions, rotations = np.empty((0, 3)), np.empty((0, 3, 3))
        if self.frames:
            nodes, positions, rotations = (
                np.array(part) for part in zip(*self.frames, strict=True)
            )
        return Execution(
            status=status,
            error=error,
            final_nodes=self.scene.rope.nodes(),
            gripper_distances=distances,
            max_executed_distance_m=max_distance,
            overstretched=self.scene.config.rope.is_overstretched(max_distance),
            severed=self.severed_frame >= 0,
            severed_frame=self.severed_frame,
            severed_time_s=self.severed_time,
            ik_max_error_m=self.ik_error,
            steps=self.steps,
            frame_nodes=nodes,
            frame_tcp_positions=positions,
            frame_tcp_rotations=rotations,
        )

    def grasp(self, nodes: np.ndarray, grasp_index: int, root_yaw: float, free_yaw: float):
        """Bring both TCPs onto their nodes and grasp; an error message if one is out of reach."""
        scene = self.scene
        grips = [
            (scene.root_arm, nodes[0], root_yaw),
            (scene.free_arm, nodes[grasp_index], free_yaw),
        ]
        for arm, position, yaw in grips:
            solution = arm.solve(position, yaw)
            if solution.error_m > scene.config.ik_tolerance_m:
                # From HOME the damped least squares can stall a few mm short; refine further.
                solution = arm.solve(position, yaw, refinements=_GRASP_REFINEMENTS)
            arm.set_joints(solution.joints)
            self.ik_error = max(self.ik_error, solution.error_m)
            if solution.error_m > scene.config.ik_tolerance_m:
                return f"grasp at {np.round(position, 3)} missed by {solution.error_m:.4f} m"
        self.root_tcp = scene.root_arm.tcp_position()  # the root arm holds still from here
        _grasp(scene, scene.root_arm, 0, fixed=True)
        self.free_grasp = _grasp(scene, scene.free_arm, grasp_index, fixed=False)
        return None

    def follow(self, waypoints: np.ndarray, yaws: np.ndarray) -> Execution:
        """Settle, move the free TCP through the waypoints, settle; the outcome."""
        scene, config = self.scene, self.scene.config
        current, current_yaw = scene.free_arm.tcp_position(), yaws[0]
        step_length = config.max_tcp_speed_m_s * config.time_step_s
        for _ in range(self.settle_ticks):
            if message := self.tick(0):
                return self.result("sim_error", message)
        for frame, (target, yaw) in enumerate(zip(waypoints, yaws, strict=True)):
            if self.severed_frame >= 0:
                break  # the outcome is decided; the arm stops
            ticks = max(1, int(np.ceil(np.linalg.norm(target - current) / step_length)))
            turn = np.angle(np.exp(1j * (yaw - current_yaw)))
            for k in range(1, ticks + 1 + _CATCH_UP_TICKS):
                fraction = min(k / ticks, 1.0)
                error = self.track(
                    scene.free_arm,
                    current + fraction * (target - current),
                    current_yaw + fraction * turn,
                )
                if message := self.tick(frame):
                    return self.result("sim_error", message)
                if self.severed_frame >= 0 or (k >= ticks and error <= config.ik_tolerance_m):
                    break
            else:
                return self.result(
                    "unreachable",
                    f"waypoint {frame} at {np.round(target, 3)} missed by {error:.4f} m",
                )
            current, current_yaw = target, current_yaw + turn
            if self.severed_frame < 0:
                self.frames.append((self.nodes.copy(), *scene.free_arm.tcp_pose()))
        for _ in range(self.settle_ticks):
            if message := self.tick(len(waypoints) - 1):
                return self.result("sim_error", message)
        return self.result("ok")

    def tick(self, frame: int) -> str | None:
        """Step the physics once; check health and stretch. Returns an error or None."""
        scene, config = self.scene, self.scene.config
        scene.step()
        if self.on_tick is not None:
            self.on_tick()
        distance = float(np.linalg.norm(scene.free_arm.tcp_position() - self.root_tcp))
        self.distances.append(distance)
        nodes, speed = scene.rope.nodes_and_speed()
        self.nodes = nodes
        if not np.all(np.isfinite(nodes)):
            return "rope state is not finite"
        lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        length_error = np.abs(lengths - config.rope.segment_length_m).max()
        if length_error > _SEGMENT_TOLERANCE_M:
            return f"segment length off by {length_error:.4f} m"
        if speed > config.max_speed_m_s:
            return f"rope speed above {config.max_speed_m_s} m/s"
        if self.free_grasp is not None:
            force = np.linalg.norm(
                p.getConstraintState(self.free_grasp, physicsClientId=scene.client)[:3]
            )
            too_far = distance > config.rope.length_m + config.sever_tolerance_m
            if too_far or force > config.tensile_limit_n:
                p.removeConstraint(self.free_grasp, physicsClientId=scene.client)
                self.free_grasp = None
                self.severed_frame = frame
                self.severed_time = self.steps * config.time_step_s
        return None

    def track(self, arm: Arm, target: np.ndarray, yaw: float) -> float:
        """Move `arm` one tick towards (target, yaw) within its joint speed limits; FK error."""
        error = arm.step_towards(target, yaw, arm.max_velocity * self.scene.config.time_step_s)
        self.ik_error = max(self.ik_error, error)
        return error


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
    """Run one plan from a fresh build of `scene`.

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
        rope's segment at the grasp node, held).
    fixtures : tuple of Cylinder, optional
        Static fixtures the task stands in the scene (e.g. the winding task's shaft).
    on_tick : callable, optional
        Called after every physics step (e.g. to render frames of a replay).
    """
    waypoints = _checked_waypoints(waypoints, yaws, grasp_index, scene.config.rope.segments)
    scene.build(nodes, root_pose, fixtures)
    run = _Run(scene, on_tick)
    for _ in range(run.settle_ticks):  # the rope comes to rest on the table before the grasp
        scene.step()
        if on_tick is not None:
            on_tick()
    start = scene.rope.nodes()
    if waypoints.shape[1] == 2:
        waypoints = np.column_stack([waypoints, np.full(len(waypoints), start[0, 2])])
    if yaws is None:
        segment = min(grasp_index, len(start) - 2)
        step = start[segment + 1] - start[segment]
        yaws = np.full(len(waypoints), np.arctan2(step[1], step[0]))
    if message := run.grasp(start, grasp_index, root_pose[2], yaws[0]):
        return run.result("unreachable", message)
    return run.follow(waypoints, np.asarray(yaws, dtype=float))


def _checked_waypoints(waypoints, yaws, grasp_index: int, segments: int) -> np.ndarray:
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[1] not in (2, 3) or len(waypoints) < 1:
        raise ValueError(
            f"Expected `waypoints` to have shape (T, 2) or (T, 3), got {waypoints.shape}."
        )
    if not np.all(np.isfinite(waypoints)):
        raise ValueError("Expected `waypoints` to contain only finite values.")
    if yaws is not None and np.shape(yaws) != (len(waypoints),):
        raise ValueError(
            f"Expected `yaws` to have shape ({len(waypoints)},), got {np.shape(yaws)}."
        )
    if not 0 < grasp_index <= segments:
        raise ValueError(f"Expected `grasp_index` in [1, {segments}], got {grasp_index}.")
    return waypoints


def _grasp(scene: Scene, arm: Arm, node: int, fixed: bool) -> int:
    """Constrain `arm`'s TCP to rope `node` where they are now; returns the constraint id."""
    client, rope = scene.client, scene.rope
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
        p.JOINT_FIXED if fixed else p.JOINT_POINT2POINT,
        [0, 0, 0],
        parentFramePosition=[0, 0, 0],
        childFramePosition=offset,
        parentFrameOrientation=[0, 0, 0, 1],
        childFrameOrientation=relative,
        physicsClientId=client,
    )
    p.changeConstraint(constraint, maxForce=scene.config.grasp_max_force_n, physicsClientId=client)
    return constraint
