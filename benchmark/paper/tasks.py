"""The paper's tasks: Fig. 6's straightening and Fig. 7's winding around a shaft, scored as
Section V scores them (`PaperScores`): the planned and executed gripper distance, overstretch
and severing, and the final shape's distortion, ours and the paper's measure.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from tsmrpm_bench.grid import TRAINING_STATE, RopeState
from tsmrpm_bench.paper.table import PAPER
from tsmrpm_bench.records import Column, Scores, Status, TrialResult, error_message
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import Cylinder, Grasp, Motion, Step
from tsmrpm_bench.tasks import (
    EXECUTION_SCORES,
    FAILED_PENALTY,
    REWARD_PENALTY,
    SHAPE_UNIT,
    RopeTask,
    register_task,
    to_root_frame,
)

from tsmrpm import RPMConfig, shape_distortion


def one_grasp_step(state: RopeState, config: SimConfig, waypoints, yaws) -> Step:
    """The paper's step: the root arm clamps the root, the free arm grasps the free end and
    takes it through `waypoints` (T, 2 or 3) at `yaws` (T,)."""
    yaws = np.asarray(yaws, dtype=float)
    grasps = (
        Grasp("root", 0, state.root_pose[2], rigid=True),
        Grasp("free", config.rope.segments, yaws[0]),
    )
    return Step(grasps=grasps, motions=(Motion("free", np.asarray(waypoints), yaws),))


PAPER_SCORES = (
    Column(
        "distortion_m2",
        "float",
        "objective of Eq. (1) registering the demonstration's final shape onto the trial's, "
        "both in their root's frame, with the run's registration settings (m^2)",
        summary="spread",
        label="distortion",
        scale=1e5,
        unit=SHAPE_UNIT,
    ),
    Column(
        "paper_distortion_m2",
        "float",
        "the same with the paper's plain algorithm (no affine regularisation, one start), the "
        "measure of the paper's Table I (m^2)",
        summary="spread",
        label="paper's measure",
        scale=1e5,
        unit=SHAPE_UNIT,
        optional=True,  # rows written before version 0.3 lack it
    ),
    Column(
        "max_gripper_distance_m",
        "float",
        "largest distance between the grippers along the plan (m)",
    ),
    Column(
        "overstretched",
        "bool",
        "True when that distance exceeds the rope's length (the paper's criterion)",
        summary="rate",
    ),
    *EXECUTION_SCORES,
    Column(
        "severed_frame", "int", "the waypoint being approached when it severed; empty if it did not"
    ),
    Column("grasp_index", "int", "the rope node the free arm grasped (0 = root)"),
)


def planar_distortion(demonstrated: np.ndarray, final: np.ndarray, config: RPMConfig) -> float:
    """Shape distortion on the table: the objective of Eq. (1) registering the demonstrated
    final shape onto the trial's (planar), one rotation start."""
    return shape_distortion(demonstrated[:, :2], final[:, :2], replace(config, rotation_starts=1))


def max_gripper_distance(
    root: np.ndarray, grasp: np.ndarray | None, waypoints: np.ndarray
) -> float:
    """The largest distance between the grippers along a plan as the robot moves it.

    Parameters
    ----------
    root : (2,) array
        Where the root gripper holds the rope (it holds still).
    grasp : (2,) array or None
        The rope node the free gripper grasps, where its path starts (None: it grasps
        nothing, and its path starts at the first waypoint).
    waypoints : (T, 3) array
        The free gripper's waypoints, reached in straight lines. The distance is convex along
        each line, so the largest is at a waypoint or at the grasp.
    """
    height = waypoints[0, 2]
    path = waypoints if grasp is None else np.vstack([np.r_[grasp, height], waypoints])
    return float(np.linalg.norm(path - np.r_[root, height], axis=1).max())


class PaperScores:
    """The paper's scores (Section V) of a one-step rope task: the planned and executed
    gripper distance, overstretch and severing, and the final shape's distortion, ours and the
    paper's measure. A task's `distortion` may be replaced (the default is
    `planar_distortion`), and `paper_distortion` with it."""

    scores: ClassVar[tuple[Column, ...]] = PAPER_SCORES
    reference: ClassVar[Any] = PAPER  # the report sets the run beside the paper's Table I

    def report_figures(self, trials, config, demo, folder, conditions):
        """The paper's figures (`paper.figures`)."""
        from tsmrpm_bench.paper.figures import report_figures

        return report_figures(trials, config, demo, folder, conditions)

    def distortion(self, demonstrated: np.ndarray, final: np.ndarray, config: RPMConfig) -> float:
        """How far a trial's final rope (N + 1, 3), in its root's frame, is from the
        demonstration's final rope (N + 1, 3); 0 for the same shape."""
        return planar_distortion(demonstrated, final, config)

    def paper_distortion(
        self, demonstrated: np.ndarray, final: np.ndarray, config: RPMConfig
    ) -> float:
        """The paper's measure: `distortion` with the plain algorithm (Eq. 1, no affine
        regularisation, one start), the run's schedule otherwise kept."""
        # The paper's algorithm as written: no affine regularisation, one rotation start.
        plain = replace(config, affine_regularization=0.0, rotation_starts=1)
        return self.distortion(demonstrated, final, plain)

    def reward(self, values: Mapping[str, Any]) -> float:
        """The Gymnasium environments' reward at a trial's end, from its scores: minus the
        distortion in the report's unit (1e-5 m^2), minus REWARD_PENALTY for an overstretching
        plan and again for a severed rope; minus FAILED_PENALTY where the final shape was not
        measured (the trial failed)."""
        distortion = values.get("distortion_m2")
        if distortion is None or not np.isfinite(distortion):
            return -FAILED_PENALTY
        penalties = bool(values.get("overstretched")) + bool(values.get("severed"))
        return -1e5 * float(distortion) - REWARD_PENALTY * penalties

    def score(self, result: TrialResult) -> Scores:
        trial, plan, observed = result.trial, result.plans[0], result.observed[0]
        nodes = observed.nodes
        motion = plan.motions[0]
        # A policy's free gripper may move without grasping (a method's always grasps).
        grasp_index = next((g.node for g in plan.grasps if g.arm == motion.arm), None)
        grasp = None if grasp_index is None else nodes[grasp_index]
        planned = max_gripper_distance(nodes[0], grasp, motion.waypoints)
        values: dict[str, Any] = dict(
            max_gripper_distance_m=planned,
            overstretched=bool(trial.simulation.rope.is_overstretched(planned)),
            grasp_index=grasp_index,
        )
        execution = result.execution
        if execution is None:
            return Scores(values)
        values.update(
            max_executed_distance_m=execution.max_executed_distance_m,
            severed=bool(execution.severed),
            severed_frame=execution.severed_frame if execution.severed else None,
            distortion_m2=float("nan"),
            paper_distortion_m2=float("nan"),
        )
        if execution.status != Status.OK:
            return Scores(values)
        demonstrated = result.demonstration.final_nodes
        try:
            final = to_root_frame(execution.final_nodes, trial.state.root_pose)
            values["distortion_m2"] = self.distortion(demonstrated, final, trial.measure)
            values["paper_distortion_m2"] = self.paper_distortion(
                demonstrated, final, trial.measure
            )
        except Exception as failure:  # noqa: BLE001 - the measurements so far are kept
            return Scores(values, f"shape distortion: {error_message(failure)}")
        return Scores(values)


# The straightening teacher never takes the free end farther from the root than this.
STRAIGHTEN_REACH = 0.99


@dataclass(frozen=True)
class Straighten(PaperScores, RopeTask):
    """Fig. 6: the free end moves until the rope is a straight line along the root's heading;
    the corner of the training L opens from theta_c to 180 deg, the far side kept straight,
    the free end never farther from the root than STRAIGHTEN_REACH of the rope's length."""

    name: str = "straighten"
    training_state: RopeState = TRAINING_STATE

    def teacher(self, frames: int, config: SimConfig) -> tuple[Step, ...]:
        length, state = config.rope.length_m, self.training_state
        t = np.linspace(0.0, 1.0, frames)
        heading = np.radians(180.0 - state.theta_c_deg) * (1.0 - t)
        side = length - state.l0_m
        ends = np.column_stack([state.l0_m + side * np.cos(heading), side * np.sin(heading)])
        reach = np.linalg.norm(ends, axis=1)
        ends *= np.minimum(1.0, STRAIGHTEN_REACH * length / reach)[:, None]
        return (one_grasp_step(state, config, ends, heading),)


@dataclass(frozen=True)
class Wind(PaperScores, RopeTask):
    """Fig. 7: bend the rope 90 deg tightly around a vertical shaft that stands beside the
    rope's middle; the training rope lies straight along x."""

    name: str = "wind"
    training_state: RopeState = RopeState(0.0, 0.0, 0.0, 0.20, 180.0)
    shaft_radius_m: float = 0.02
    shaft_height_m: float = 0.10

    def shaft_position(self, nodes: np.ndarray, config: SimConfig) -> np.ndarray:
        """The shaft's axis (2,): touching the rope's left side at the middle node."""
        middle = len(nodes) // 2
        tangent = nodes[middle + 1] - nodes[middle - 1]
        normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
        return nodes[middle] + (self.shaft_radius_m + config.rope.radius_m) * normal

    def fixtures(self, nodes, config) -> tuple[Cylinder, ...]:
        x, y = self.shaft_position(nodes, config)
        return (Cylinder(float(x), float(y), self.shaft_radius_m, self.shaft_height_m),)

    def teacher(self, frames: int, config: SimConfig) -> tuple[Step, ...]:
        """Swing the free end about the shaft until the far half has wrapped a quarter turn
        around it (the rope leaves the shaft's side heading +y), keeping 5 mm of slack."""
        length = config.rope.length_m
        t = np.linspace(0.0, 1.0, frames)
        nodes = self.training_state.nodes(length, config.rope.segments)
        centre = self.shaft_position(nodes, config)
        wrap = self.shaft_radius_m + config.rope.radius_m
        start = np.array([length / 2, -centre[1]])
        end = np.array([wrap, length / 2 - np.pi / 2 * wrap])
        angle = np.arctan2(start[1], start[0]) + t * (
            np.arctan2(end[1], end[0]) - np.arctan2(start[1], start[0])
        )
        reach = np.linalg.norm(start) + t * (np.linalg.norm(end) - np.linalg.norm(start)) - 0.005
        ends = centre + reach[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
        return (one_grasp_step(self.training_state, config, ends, np.radians(90.0) * t),)


STRAIGHTEN = register_task(Straighten())
WIND = register_task(Wind())
