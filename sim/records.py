"""What the simulation takes and gives as data: fixtures, grasps, motions, the steps they make,
and the record of an execution.

Plain records (NumPy only), so that tasks, methods and reports build and read them without
PyBullet. The scene knows no task: a task hands it fixtures and steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tsmrpm._validation import check_config_fields

ARMS = ("root", "free")  # the arm standing by the rope's root, and the one across the table


def root_frame(root_pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Origin (2,) and rotation (2, 2) of the frame at P0 with x along theta0."""
    x, y, heading = root_pose
    c, s = np.cos(heading), np.sin(heading)
    return np.array([x, y]), np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Cylinder:
    """A static vertical cylinder standing on the table (e.g. the winding task's shaft).

    Attributes
    ----------
    x_m, y_m : float
        Where its axis meets the table.
    radius_m, height_m : float
        Its size.
    """

    x_m: float
    y_m: float
    radius_m: float
    height_m: float

    def __post_init__(self):
        check_config_fields(self, positive=("radius_m", "height_m"))


@dataclass(frozen=True)
class Grasp:
    """An arm takes hold of a rope node.

    Attributes
    ----------
    arm : {"root", "free"}
    node : int
        The rope node, 0 its root.
    yaw : float
        The gripper's yaw about the vertical when it closes (rad).
    rigid : bool
        A clamp that holds the node's position and the segment's direction (as the root arm
        holds the root), or else a point hold that lets the rope turn.
    """

    arm: str
    node: int
    yaw: float
    rigid: bool = False

    def __post_init__(self):
        _check_arm(self.arm, "Grasp.arm")


@dataclass(frozen=True)
class Motion:
    """An arm's TCP moves through waypoints, reached in straight lines.

    Attributes
    ----------
    arm : {"root", "free"}
    waypoints : (T, 2) or (T, 3) array
        TCP positions; planar ones move at the height of the rope's root.
    yaws : (T,) array
        The gripper's yaw about the vertical at each waypoint.
    """

    arm: str
    waypoints: np.ndarray
    yaws: np.ndarray

    def __post_init__(self):
        _check_arm(self.arm, "Motion.arm")


@dataclass(frozen=True)
class Step:
    """One step of a manipulation: arms let go, arms grasp, the rope settles, the arms move
    (two moving arms move frame by frame together, so their waypoints are as many), the rope
    settles.

    Attributes
    ----------
    releases : tuple of str
        The arms that let go first.
    grasps : tuple of Grasp
        Then the grasps to make, in order.
    motions : tuple of Motion
        One or both arms' paths; at most one per arm.
    settle_s : float, optional
        How long the rope settles after the motions (default None: the scene's
        `SimConfig.settle_s`); a step of releases alone with a long settle lets the rope
        rest free (the overhand task's last step).
    """

    releases: tuple[str, ...] = ()
    grasps: tuple[Grasp, ...] = ()
    motions: tuple[Motion, ...] = ()
    settle_s: float | None = None

    def __post_init__(self):
        if self.settle_s is not None and not (np.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ValueError(f"Expected `settle_s` >= 0 or None, got {self.settle_s!r}.")
        for arm in self.releases:
            _check_arm(arm, "Step.releases")
        arms = [motion.arm for motion in self.motions]
        if len(set(arms)) != len(arms):
            raise ValueError(f"Expected at most one motion per arm, got motions of {arms}.")
        frames = {len(motion.waypoints) for motion in self.motions}
        if len(frames) > 1:
            raise ValueError(
                f"Expected the arms' motions to have as many waypoints, got {sorted(frames)}."
            )

    @property
    def frames(self) -> int:
        """The waypoints of each motion (0 for a step without motion)."""
        return len(self.motions[0].waypoints) if self.motions else 0


@dataclass(frozen=True)
class StepRecord:
    """What one step recorded when the moving arms reached each waypoint.

    Attributes
    ----------
    nodes : (k, N + 1, 3) array
        The rope at each of the first k waypoints (k is less than the step's frames when it
        stopped early or the rope severed).
    tcp_positions : (A, k, 3) array
        The TCP of each of the step's A moving arms then, in the order of its motions.
    tcp_rotations : (A, k, 3, 3) array
        Their orientations.
    final_nodes : (N + 1, 3) array
        The rope at rest after the step.
    """

    nodes: np.ndarray
    tcp_positions: np.ndarray
    tcp_rotations: np.ndarray
    final_nodes: np.ndarray


@dataclass(frozen=True)
class Execution:
    """Outcome of a run of steps.

    Attributes
    ----------
    status : str
        "ok" (a severed rope is an outcome, not a failure), "unreachable" or "sim_error".
    error : str
        Why, when status is not "ok".
    final_nodes : (N + 1, 3) array
        The rope at the end.
    gripper_distances : (ticks,) array
        Distance between the two TCPs at every tick since the first grasp.
    max_executed_distance_m : float
        The largest of them.
    overstretched : bool
        Whether it exceeded the rope's length (the paper's criterion, as executed).
    severed : bool
        Whether the rope severed.
    severed_step : int
        The step in which it severed (-1 if it did not).
    severed_frame : int
        The waypoint of that step being approached when it severed (-1 if it did not).
    severed_time_s : float
        Simulated time of severing (nan if it did not).
    ik_max_error_m : float
        Largest distance between a gripper's target and its TCP by FK, over all ticks.
    steps : int
        Physics steps simulated.
    step_records : tuple of StepRecord
        One per step performed (the last one cut short where the run stopped in it).
    """

    status: str
    error: str
    final_nodes: np.ndarray
    gripper_distances: np.ndarray
    max_executed_distance_m: float
    overstretched: bool
    severed: bool
    severed_step: int
    severed_frame: int
    severed_time_s: float
    ik_max_error_m: float
    steps: int
    step_records: tuple[StepRecord, ...]

    @property
    def frame_nodes(self) -> np.ndarray:
        """The rope at every recorded waypoint of every step, (k, N + 1, 3)."""
        return np.concatenate([record.nodes for record in self.step_records])


def _check_arm(arm: str, name: str) -> None:
    if arm not in ARMS:
        raise ValueError(f"Expected `{name}` to be one of {', '.join(ARMS)}, got {arm!r}.")
