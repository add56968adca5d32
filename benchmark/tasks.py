"""Manipulation tasks: each one object that owns its fixtures, its scripted teacher and how a
final shape is compared, registered by name as methods are (see :mod:`plugins`).

The scene knows no task: a task hands it fixtures as data (:class:`sim.fixtures.Cylinder`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np
from tsmrpm_bench.grid import TRAINING_STATE, RopeState
from tsmrpm_bench.plugins import Registry
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.fixtures import Cylinder

from tsmrpm import RPMConfig, shape_distortion


@dataclass(frozen=True)
class TeacherPath:
    """The scripted teacher's free-end waypoints (frames, 2) and gripper yaws (frames,)."""

    waypoints: np.ndarray
    yaws: np.ndarray


@runtime_checkable
class Task(Protocol):
    """The protocol of a task."""

    name: str
    training_state: RopeState

    def fixtures(self, nodes: np.ndarray, config: SimConfig) -> tuple[Cylinder, ...]:
        """What stands beside a rope lying at `nodes` (N + 1, 2), in training and at test."""

    def teacher(self, frames: int, config: SimConfig) -> TeacherPath:
        """The demonstration's free-end path on the training rope, `frames` waypoints."""

    def distortion(self, demonstrated: np.ndarray, final: np.ndarray, config: RPMConfig) -> float:
        """How far a trial's final rope (N + 1, 3), in its root's frame, is from the
        demonstration's final rope (N + 1, 3); 0 for the same shape.

        A task may also define ``paper_distortion(demonstrated, final, config)``, the measure
        the paper reports; without it, :func:`task_paper_distortion` calls `distortion` with
        the plain algorithm's settings (:data:`PLAIN_SETTINGS`)."""


TASKS: Registry[Task] = Registry("task")


def register_task(task: Task) -> Task:
    """Make `task` available by its name (to configs and the CLI)."""
    if not isinstance(task, Task):
        raise TypeError(
            "Expected a task with `name`, `training_state`, `fixtures`, `teacher` and "
            f"`distortion`, got {type(task)!r}."
        )
    return TASKS.register(task)


def planar_distortion(demonstrated: np.ndarray, final: np.ndarray, config: RPMConfig) -> float:
    """Shape distortion on the table: the objective of Eq. (1) registering the demonstrated
    final shape onto the trial's (planar), one rotation start."""
    return shape_distortion(demonstrated[:, :2], final[:, :2], replace(config, rotation_starts=1))


# The paper's algorithm as written: no affine regularisation, one rotation start.
PLAIN_SETTINGS = {"affine_regularization": 0.0, "rotation_starts": 1}


def task_paper_distortion(
    task: Task, demonstrated: np.ndarray, final: np.ndarray, config: RPMConfig
) -> float:
    """The paper's measure of a final shape: the task's own `paper_distortion` if it has one,
    else its `distortion` with the plain algorithm of the paper (Eq. 1, no affine
    regularisation, one start), the run's schedule otherwise kept."""
    own = getattr(task, "paper_distortion", None)
    if own is not None:
        return own(demonstrated, final, config)
    return task.distortion(demonstrated, final, replace(config, **PLAIN_SETTINGS))


# The straightening teacher never takes the free end farther from the root than this.
STRAIGHTEN_REACH = 0.99


@dataclass(frozen=True)
class Straighten:
    """Fig. 6: the free end moves until the rope is a straight line along the root's heading;
    the corner of the training L opens from theta_c to 180 deg, the far side kept straight,
    the free end never farther from the root than STRAIGHTEN_REACH of the rope's length."""

    name: str = "straighten"
    training_state: RopeState = TRAINING_STATE

    def fixtures(self, nodes, config) -> tuple[Cylinder, ...]:
        return ()

    def teacher(self, frames: int, config: SimConfig) -> TeacherPath:
        length, state = config.rope.length_m, self.training_state
        t = np.linspace(0.0, 1.0, frames)
        heading = np.radians(180.0 - state.theta_c_deg) * (1.0 - t)
        side = length - state.l0_m
        ends = np.column_stack([state.l0_m + side * np.cos(heading), side * np.sin(heading)])
        reach = np.linalg.norm(ends, axis=1)
        ends *= np.minimum(1.0, STRAIGHTEN_REACH * length / reach)[:, None]
        return TeacherPath(waypoints=ends, yaws=heading)

    def distortion(self, demonstrated, final, config) -> float:
        return planar_distortion(demonstrated, final, config)


@dataclass(frozen=True)
class Wind:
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

    def teacher(self, frames: int, config: SimConfig) -> TeacherPath:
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
        return TeacherPath(waypoints=ends, yaws=np.radians(90.0) * t)

    def distortion(self, demonstrated, final, config) -> float:
        return planar_distortion(demonstrated, final, config)


register_task(Straighten())
register_task(Wind())
