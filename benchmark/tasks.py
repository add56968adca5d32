"""Manipulation tasks: each one object that owns its trial, registered by name as methods are
(see `plugins`).

A task owns
- its test states (`states`): the paper's L grid for `straighten` and `wind`, or states
  sampled from the run's seed (`SampledStates`), and the columns that name a state;
- its observation model (`observation_model`, set by the config's ``[observation]``): the
  rope's nodes with noise and drops (`records.NodeObservation`) by default;
- optionally its own rope and layout (`simulation`, a `sim.config.SimConfig`): the
  defaults of a config's ``[simulation]`` for it (the paper's otherwise);
- its demonstration, as the steps its scripted teacher makes on the training rope
  (`teacher`): grasps and releases by either arm, waypoints for one or both arms;
- what stands in the scene beside the rope (`fixtures`), as data;
- its scores (`scores`, typed columns of its own, and `score`), from which the report builds
  its tables.

The scene knows no task. A new task is one file that calls `register_task`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS, TRAINING_STATE, RopeState, StateGrid
from tsmrpm_bench.plugins import Registry, hook
from tsmrpm_bench.records import (
    Column,
    NodeObservation,
    ObservationDefaults,
    ObservationModel,
    Scores,
    Status,
    Trial,
    TrialResult,
    error_message,
    row_columns,
)
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import Cylinder, Grasp, Motion, Step, root_frame

from tsmrpm import RPMConfig, shape_distortion


@runtime_checkable
class Task(Protocol):
    """The protocol of a task (`RopeTask` gives the defaults)."""

    @property
    def name(self) -> str: ...

    @property
    def training_state(self) -> Any:
        """The rope the teacher demonstrates on (a state as `states` gives them)."""

    @property
    def observation_model(self) -> type[ObservationModel]:
        """The observation model, whose settings are the config's ``[observation]``."""

    @property
    def state_columns(self) -> tuple[Column, ...]:
        """The columns that name a test state."""

    @property
    def scores(self) -> tuple[Column, ...]:
        """Its typed score columns, summarised by the report."""

    def states(self, grid: StateGrid, seed: int) -> Sequence[Any]:
        """The test states (each with `nodes(length_m, segments)` and `root_pose`), in
        trial-id order; `grid` is the config's ``[grid]``."""

    def fixtures(self, nodes: np.ndarray, config: SimConfig) -> tuple[Cylinder, ...]:
        """What stands beside a rope lying at `nodes` (N + 1, 2), in training and at test."""

    def teacher(self, frames: int, config: SimConfig) -> tuple[Step, ...]:
        """The demonstration's steps on the training rope, `frames` waypoints a motion."""

    def score(self, result: TrialResult) -> Scores:
        """The values of the task's `scores` columns for one trial; `result.execution` is
        None where the first step could not be executed."""

    @property
    def simulation(self) -> SimConfig:
        """Its rope and layout: the defaults of a config's ``[simulation]``."""

    def reward(self, values: Mapping[str, Any]) -> float:
        """The Gymnasium environments' reward at a trial's end, from its row's `values`."""


# What a task must have; the other hooks of `Task` have `RopeTask`'s defaults.
REQUIRED_HOOKS = ("name", "training_state", "observation_model", "state_columns", "scores",
                  "states", "fixtures", "teacher", "score")  # fmt: skip
DECLARED_HOOKS = ("simulation", "reward")

TASKS: Registry[Task] = Registry("task")


def columns_of(task: Task, model: type[ObservationModel] | None = None) -> tuple[Column, ...]:
    """The columns of `task`'s rows, observed by `model` (default the task's own): what the
    observation measures of itself goes before the task's scores."""
    model = model or task.observation_model
    scores = (*hook(model, "measured", ObservationDefaults), *task.scores)
    return row_columns(task.state_columns, model.columns, scores)


def trial_columns(task: Task, model: type[ObservationModel] | None = None) -> list[str]:
    """The columns that say which trial a row is of, beside its id: the state's, the
    observation's settings and the swept settings."""
    named = (*task.state_columns, *(model or task.observation_model).columns)
    return [*(column.name for column in named), "setting"]


def identity(trial: Trial) -> dict:
    """The cells that identify a trial's rows: its id, task, state, observation settings,
    swept settings and the config's fingerprint."""
    cells = {"trial_id": trial.trial_id, "task": trial.task, "config_id": trial.config_id}
    for column in TASKS.get(trial.task).state_columns:
        cells[column.name] = getattr(trial.state, column.name)
    for column in trial.observation.columns:
        cells[column.name] = getattr(trial.observation, column.name)
    cells["setting"] = trial.setting
    return cells


def register_task(task: Task) -> Task:
    """Make `task` available by its name (to configs and the CLI). A task without the hooks
    version 0.6 declares (`simulation`, `reward`) is registered with a DeprecationWarning,
    and gets `RopeTask`'s defaults until version 0.7."""
    if not all(hasattr(task, name) for name in REQUIRED_HOOKS):
        raise TypeError(
            "Expected a task with `name`, `training_state`, `observation_model`, "
            "`state_columns`, `scores`, `states`, `fixtures`, `teacher` and `score` (see "
            f"tsmrpm_bench.tasks.RopeTask), got {type(task)!r}."
        )
    for name in DECLARED_HOOKS:
        hook(task, name, RopeTask)  # says which it lacks, once
    return TASKS.register(task)


@dataclass(frozen=True)
class SampledStates(Sequence):
    """`size` test states drawn from a seed: state i is ``sample(default_rng([seed, i]))``,
    the same whatever else the run holds."""

    size: int
    seed: int
    sample: Callable[[np.random.Generator], Any]

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, index):
        if not 0 <= index < self.size:
            raise IndexError(f"Expected a state index in [0, {self.size}), got {index}.")
        return self.sample(np.random.default_rng([self.seed, index]))


class RopeTask:
    """Defaults of a task on the paper's rope: the L grid's states, the node observation, no
    fixtures. A task subclasses it (as a frozen dataclass with `name` and `training_state`)
    and gives its `teacher`, `scores` and `score`."""

    observation_model: ClassVar[type[ObservationModel]] = NodeObservation
    simulation: ClassVar[SimConfig] = SimConfig()  # the paper's rope and layout
    state_columns: ClassVar[tuple[Column, ...]] = ROPE_STATE_COLUMNS
    scores: ClassVar[tuple[Column, ...]] = ()

    def states(self, grid: StateGrid, seed: int) -> Sequence[Any]:
        return grid

    def fixtures(self, nodes, config) -> tuple[Cylinder, ...]:
        return ()

    def reward(self, values: Mapping[str, Any]) -> float:
        """No reward: a task gives its own (`PaperScores.reward`, the loop's)."""
        return 0.0


def one_grasp_step(state: RopeState, config: SimConfig, waypoints, yaws) -> Step:
    """The paper's step: the root arm clamps the root, the free arm grasps the free end and
    takes it through `waypoints` (T, 2 or 3) at `yaws` (T,)."""
    yaws = np.asarray(yaws, dtype=float)
    grasps = (
        Grasp("root", 0, state.root_pose[2], rigid=True),
        Grasp("free", config.rope.segments, yaws[0]),
    )
    return Step(grasps=grasps, motions=(Motion("free", np.asarray(waypoints), yaws),))


# -- the paper's scores ----------------------------------------------------------------------

SHAPE_UNIT = "1e-5 m²"
# What the simulation did, for any task that executes grasps and motions.
EXECUTION_SCORES = (
    Column(
        "max_executed_distance_m", "float", "largest gripper distance the simulation reached (m)"
    ),
    Column("severed", "bool", "True when the simulated rope severed", summary="rate"),
)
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


def to_root_frame(points: np.ndarray, root_pose) -> np.ndarray:
    """Points (k, 3) with their planar part in the frame of the root pose (origin at P0, x
    along theta0); the training rope's root frame is the world frame, so final shapes compare
    directly."""
    origin, rotation = root_frame(root_pose)
    framed = np.array(points, dtype=float)
    framed[:, :2] = (framed[:, :2] - origin) @ rotation
    return framed


def crossings_from_above(nodes: np.ndarray) -> list[tuple[float, float, bool]]:
    """A rope's crossings seen from above: (s_near, s_far, far_over) for every pair of
    segments that are not neighbours and cross in the table's plane, s the crossing's
    position in segments from the root (s_near < s_far), far_over whether the part nearer
    the free end lies on top there; in the order of the near segment, then the far one."""
    planar, heights = nodes[:, :2], nodes[:, 2]
    found = []
    for near_segment in range(len(nodes) - 1):
        start, along = planar[near_segment], planar[near_segment + 1] - planar[near_segment]
        for far_segment in range(near_segment + 2, len(nodes) - 1):
            other, across = planar[far_segment], planar[far_segment + 1] - planar[far_segment]
            denominator = along[0] * across[1] - along[1] * across[0]
            if abs(denominator) < 1e-15:
                continue  # parallel
            gap = other - start
            t = (gap[0] * across[1] - gap[1] * across[0]) / denominator  # along the near one
            u = (gap[0] * along[1] - gap[1] * along[0]) / denominator  # along the far one
            if 0.0 <= t < 1.0 and 0.0 <= u < 1.0:
                low, rise = heights[near_segment], heights[near_segment + 1]
                high, climb = heights[far_segment], heights[far_segment + 1]
                near = low + t * (rise - low)
                far = high + u * (climb - high)
                found.append((near_segment + t, far_segment + u, bool(far > near)))
    return found


def gripper_distance_3d(root: np.ndarray, grasp: np.ndarray, waypoints: np.ndarray) -> float:
    """The largest straight-line distance between the root gripper at `root` (3,) and the free
    gripper along a plan that starts at `grasp` (3,) and goes through `waypoints` (T, 3) in
    straight lines (convex along each, so the largest is at a waypoint or the grasp)."""
    path = np.vstack([grasp, waypoints])
    return float(np.linalg.norm(path - root, axis=1).max())


# The terminal reward's penalties (PaperScores.reward), in the distortion's unit (1e-5 m^2): an
# overstretching plan or a severed rope costs as much as Table I's mean TPS-RPM distortion,
# a failed trial more than either.
REWARD_PENALTY = 10.0
FAILED_PENALTY = 50.0


class PaperScores:
    """The paper's scores (Section V) of a one-step rope task: the planned and executed
    gripper distance, overstretch and severing, and the final shape's distortion, ours and the
    paper's measure. A task's `distortion` may be replaced (the default is
    `planar_distortion`), and `paper_distortion` with it."""

    scores: ClassVar[tuple[Column, ...]] = PAPER_SCORES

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


register_task(Straighten())
register_task(Wind())
