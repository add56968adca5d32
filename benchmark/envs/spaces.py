"""The environments' spaces: the free arm's workspace (where a waypoint is clipped to), the
Dict action keyed by arm, the grippers' and the rope's observation (the rope's from the
observation model's `space` hook)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import ARMS, root_frame

MAX_YAW_RAD = 2 * np.pi  # the methods' yaws are unwrapped: a turn either way from 0

# The free arm's workspace, gripper pointing down, as its IK reaches it from HOME at every yaw
# (measured on a grid of the arm's frame): from 0.25 m to 0.9 m of its base's axis on the
# table, to 0.85 m at 0.4 m up, within 170 degrees of its heading (joint 1's limits). The
# margins keep waypoints off the edges, where tracking may stall.
WORKSPACE_MIN_RADIUS_M = 0.30
WORKSPACE_MAX_RADIUS_M = 0.85
WORKSPACE_MAX_HEIGHT_M = 0.40
WORKSPACE_MAX_TURN_RAD = float(np.radians(150.0))
_EDGE = 1e-9  # m or rad: the rounding of a point clipped onto the workspace's edge


@dataclass(frozen=True)
class Workspace:
    """Where the free gripper may go in a trial: between `WORKSPACE_MIN_RADIUS_M` and
    `WORKSPACE_MAX_RADIUS_M` of its base's axis, within `WORKSPACE_MAX_TURN_RAD` of the
    base's heading, from the table to `WORKSPACE_MAX_HEIGHT_M` (m, world frame).

    Attributes
    ----------
    base_xy : (2,) tuple
        The free arm's base on the table.
    heading_rad : float
        The direction its base faces.
    """

    base_xy: tuple[float, float]
    heading_rad: float

    @classmethod
    def of(cls, root_pose: tuple[float, float, float], config: SimConfig) -> Workspace:
        """The workspace with the arms' fixture at `root_pose` (as `Scene.build` places it)."""
        origin, rotation = root_frame(root_pose)
        x, y, yaw = config.free_arm_base
        base = origin + rotation @ np.array([x, y])
        return cls((float(base[0]), float(base[1])), float(root_pose[2] + yaw))

    def _polar(self, point: np.ndarray) -> tuple[float, float]:
        offset = point[:2] - np.asarray(self.base_xy)
        turn = np.arctan2(offset[1], offset[0]) - self.heading_rad
        return float(np.hypot(*offset)), float(np.angle(np.exp(1j * turn)))

    def _around_base(self, point: np.ndarray) -> bool:
        # A point that `clip` put on the edge is in, whatever its last bits.
        radius, turn = self._polar(point)
        return (
            WORKSPACE_MIN_RADIUS_M - _EDGE <= radius <= WORKSPACE_MAX_RADIUS_M + _EDGE
            and abs(turn) <= WORKSPACE_MAX_TURN_RAD + _EDGE
        )

    def contains(self, point: np.ndarray) -> bool:
        """Whether `point` (3,) lies in the workspace (any height up to its top)."""
        return self._around_base(point) and point[2] <= WORKSPACE_MAX_HEIGHT_M

    def clip(self, point: np.ndarray) -> np.ndarray:
        """`point` (3,) with its distance from the base's axis, its turn from the heading and
        its height clipped to the workspace's; a point inside is returned unchanged."""
        clipped = np.array(point, dtype=float)
        if not self._around_base(clipped):
            radius, turn = self._polar(clipped)
            radius_in = float(np.clip(radius, WORKSPACE_MIN_RADIUS_M, WORKSPACE_MAX_RADIUS_M))
            turn_in = float(np.clip(turn, -WORKSPACE_MAX_TURN_RAD, WORKSPACE_MAX_TURN_RAD))
            heading = self.heading_rad + turn_in
            clipped[:2] = np.asarray(self.base_xy) + radius_in * np.array(
                [np.cos(heading), np.sin(heading)]
            )
        clipped[2] = np.clip(point[2], 0.0, WORKSPACE_MAX_HEIGHT_M)
        return clipped


def position_space(root_poses: list[tuple[float, float, float]], config: SimConfig) -> spaces.Box:
    """The free gripper's positions (3,): the box around its workspace for every one of
    `root_poses` (the arms' fixture stands at the root)."""
    bases = np.array([Workspace.of(pose, config).base_xy for pose in root_poses])
    low = [*(bases.min(axis=0) - WORKSPACE_MAX_RADIUS_M), 0.0]
    high = [*(bases.max(axis=0) + WORKSPACE_MAX_RADIUS_M), WORKSPACE_MAX_HEIGHT_M]
    return spaces.Box(np.array(low), np.array(high), dtype=np.float64)


def action_space(positions: spaces.Box, nodes: int) -> spaces.Dict:
    """The action: per driven arm (the free one; the root arm's entry comes with its own
    driving) a Dict of ``position`` (`positions`), ``yaw`` (1,) in [-MAX_YAW_RAD,
    MAX_YAW_RAD], ``grasp`` (a node of the `nodes`, -1 for none) and ``release``; and
    ``end_step``."""
    free = spaces.Dict(
        {
            "position": positions,
            "yaw": spaces.Box(-MAX_YAW_RAD, MAX_YAW_RAD, (1,), np.float64),
            "grasp": spaces.Discrete(nodes + 1, start=-1),
            "release": spaces.Discrete(2),
        }
    )
    return spaces.Dict({"free": free, "end_step": spaces.Discrete(2)})


def gripper_space(nodes: int) -> spaces.Dict:
    """A gripper's observation: its TCP's ``position`` (3,) and ``yaw`` (1,) in [-pi, pi],
    and the node it ``held`` (-1 for none)."""
    return spaces.Dict(
        {
            "position": spaces.Box(-np.inf, np.inf, (3,), np.float64),
            "yaw": spaces.Box(-np.pi, np.pi, (1,), np.float64),
            "held": spaces.Discrete(nodes + 1, start=-1),
        }
    )


def rope_space(models: list[Any], nodes: int, dim: int) -> spaces.Space:
    """The space the observation `models` (one per swept setting) declare for a rope of
    `nodes` nodes in `dim` dimensions (their `space` hook); ValueError unless it is one."""
    declared = [model.space(nodes, dim) for model in models]
    for model, space in zip(models, declared, strict=True):
        if space != declared[0]:
            raise ValueError(
                "Expected every swept observation setting to give one Gymnasium space, got "
                f"{declared[0]} for {models[0]} and {space} for {model}."
            )
    return declared[0]


def observation_space(rope: spaces.Space, nodes: int, steps: int) -> spaces.Dict:
    """The observation: the ``rope`` as the observation model sees it, the ``grippers`` by
    arm (`gripper_space`), the demonstration's ``step`` under way (of `steps`; `steps` once
    all are done) and whether it has begun (``in_step``)."""
    grippers = spaces.Dict({arm: gripper_space(nodes) for arm in ARMS})
    return spaces.Dict(
        {
            "rope": rope,
            "grippers": grippers,
            "step": spaces.Discrete(steps + 1),
            "in_step": spaces.Discrete(2),
        }
    )
