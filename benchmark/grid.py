"""The rope states of the paper's benchmark (Section V, Fig. 8): geometry and the test grid.

The grid is the test states of the paper's tasks, `straighten` and `wind` (`tasks`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from tsmrpm_bench.records import Column
from tsmrpm_bench.sim.config import RopeConfig

_ROPE = RopeConfig()  # the paper's rope: 40 cm in twenty segments


@dataclass(frozen=True)
class RopeState:
    """An L-shaped rope on the table: root at P0 heading theta0, a straight first side of
    length L0, a left turn by (180 deg - theta_c) at the corner, then straight to the end."""

    p0_x_m: float
    p0_y_m: float
    theta0_deg: float
    l0_m: float
    theta_c_deg: float

    @property
    def root_pose(self) -> tuple[float, float, float]:
        """Where the root lies and heads: (x, y, theta0 in radians), as the scene takes it."""
        return (self.p0_x_m, self.p0_y_m, float(np.radians(self.theta0_deg)))

    def nodes(self, length_m: float = _ROPE.length_m, segments: int = _ROPE.segments) -> np.ndarray:
        """The segment end points, (segments + 1, 2), ordered from the root."""
        arc = np.linspace(0.0, length_m, segments + 1)
        heading = np.radians(self.theta0_deg)
        second_heading = heading + np.radians(180.0 - self.theta_c_deg)
        first = np.minimum(arc, self.l0_m)
        second = np.maximum(arc - self.l0_m, 0.0)
        return (
            np.array([self.p0_x_m, self.p0_y_m])
            + first[:, None] * [np.cos(heading), np.sin(heading)]
            + second[:, None] * [np.cos(second_heading), np.sin(second_heading)]
        )


# The columns of a row that name where its rope's root lies and heads (any task's states).
ROOT_POSE_COLUMNS = (
    Column("p0_x_m", "float", "root position P0, x (m)"),
    Column("p0_y_m", "float", "root position P0, y (m)"),
    Column("theta0_deg", "float", "root heading theta0 (deg)"),
)
# The columns of a row that name its rope state.
ROPE_STATE_COLUMNS = (
    *ROOT_POSE_COLUMNS,
    Column("l0_m", "float", "length of the first side L0 (m)"),
    Column("theta_c_deg", "float", "interior corner angle theta_c (deg)"),
)

TRAINING_STATE = RopeState(p0_x_m=0.0, p0_y_m=0.0, theta0_deg=0.0, l0_m=0.20, theta_c_deg=90.0)


def straightening_demo(frames: int = 6) -> np.ndarray:
    """Training rope frames (frames, 21, 2): the corner opens from 90 to 180 degrees."""
    corner = TRAINING_STATE.theta_c_deg
    return np.stack(
        [
            RopeState(
                0.0, 0.0, 0.0, TRAINING_STATE.l0_m, corner + (180.0 - corner) * t / (frames - 1)
            ).nodes()
            for t in range(frames)
        ]
    )


@dataclass(frozen=True)
class StateGrid(Sequence[RopeState]):
    """A Cartesian grid of rope states; trial_id enumerates it with x slowest, theta_c fastest."""

    p0_x_m: tuple[float, ...] = (-0.20, -0.10, 0.0, 0.10, 0.20)
    p0_y_m: tuple[float, ...] = (-0.20, -0.10, 0.0, 0.10, 0.20)
    theta0_deg: tuple[float, ...] = (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)
    l0_m: tuple[float, ...] = (0.10, 0.14, 0.18, 0.22, 0.26, 0.30)
    theta_c_deg: tuple[float, ...] = (45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0)

    def __len__(self) -> int:
        return math.prod(len(axis) for axis in self._axes())

    @overload
    def __getitem__(self, index: int) -> RopeState: ...

    @overload
    def __getitem__(self, index: slice) -> list[RopeState]: ...

    def __getitem__(self, index: int | slice) -> RopeState | list[RopeState]:
        if isinstance(index, slice):
            return [self.state(trial_id) for trial_id in range(len(self))[index]]
        if not 0 <= index < len(self):
            raise IndexError(f"Expected a state index in [0, {len(self)}), got {index}.")
        return self.state(index)

    def _axes(self):
        return (self.p0_x_m, self.p0_y_m, self.theta0_deg, self.l0_m, self.theta_c_deg)

    def state(self, trial_id: int) -> RopeState:
        """The state with index `trial_id` in 0 .. len(self) - 1."""
        if not 0 <= trial_id < len(self):
            raise ValueError(f"Expected `trial_id` in [0, {len(self)}), got {trial_id}.")
        values = []
        for axis in reversed(self._axes()):
            trial_id, index = divmod(trial_id, len(axis))
            values.append(axis[index])
        return RopeState(*reversed(values))

    def states(self) -> list[RopeState]:
        """Every state, in trial_id order."""
        return [RopeState(*values) for values in itertools.product(*self._axes())]


PAPER_GRID = StateGrid()
