"""Which waypoints of the grid's plans the free arm can reach, with the gripper pointing down.

The plans come from the straightening demonstration (the equal-sided L opened at its corner
until straight, free end held). The arms stand on a fixture placed at each trial's root pose,
so a waypoint's reachability depends only on where it lies relative to the root.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd
from tsmrpm_bench.engines import open_scene
from tsmrpm_bench.grid import TRAINING_STATE, RopeState, StateGrid, straightening_demo
from tsmrpm_bench.sim.arm import HOME
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import root_frame

from tsmrpm import stretch_check, tps_transfer, tsm_transfer


def plan_waypoints(state: RopeState, method: str, demo: np.ndarray) -> np.ndarray:
    """The free gripper's planar waypoints (T, 2) for one test state.

    TPS-RPM waypoints are cut after the first one that overstretches the rope: the rope
    severs there and the arm stops.
    """
    nodes = state.nodes()
    if method == "tsm-rpm":
        return tsm_transfer(demo, nodes, demo.shape[1] - 1).positions
    positions = tps_transfer(demo[0], nodes, demo[:, -1]).positions
    length = np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum()
    over = np.flatnonzero(stretch_check(nodes[0], positions, length).distances > length)
    return positions if len(over) == 0 else positions[: over[0] + 1]


def planned_grid(grid: StateGrid, method: str) -> StateGrid:
    """The states whose plans `measure` checks: the whole grid, or for TSM-RPM, whose plans
    relative to the root depend on the rope's shape only (L0, theta_c), its rope shapes."""
    if method == "tsm-rpm":
        return StateGrid((0.0,), (0.0,), (0.0,), l0_m=grid.l0_m, theta_c_deg=grid.theta_c_deg)
    return grid


def measure(
    grid: StateGrid,
    method: str,
    every: int = 1,
    config: SimConfig = SimConfig(),
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """One row per waypoint of the plan of each state whose trial id is a multiple of
    `every`: reachable or not, IK error; `progress(done, total)` after each state."""
    demo = straightening_demo()
    rows = []
    with open_scene(config) as scene:
        scene.build(TRAINING_STATE.nodes(), (0.0, 0.0, 0.0))
        arm = scene.free_arm
        trial_ids = range(0, len(grid), every)
        for done, trial_id in enumerate(trial_ids, start=1):
            state = grid.state(trial_id)
            pose = state.root_pose
            origin, rotation = root_frame(pose)
            for index, waypoint in enumerate(plan_waypoints(state, method, demo)):
                local = rotation.T @ (waypoint - origin)  # the fixture frame of this trial
                arm.set_joints(HOME)
                solution = arm.solve(np.r_[local, config.rope.radius_m], 0.0)
                rows.append(
                    {
                        "trial_id": trial_id,
                        "method": method,
                        "waypoint": index,
                        "x_root_m": local[0],
                        "y_root_m": local[1],
                        "ik_error_m": solution.error_m,
                        "reachable": solution.error_m <= config.ik_tolerance_m,
                    }
                )
            if progress is not None:
                progress(done, len(trial_ids))
    return pd.DataFrame(rows)


def workspace_coverage(
    spacing_m: float = 0.05, radius_m: float = 0.405, config: SimConfig = SimConfig()
) -> pd.DataFrame:
    """Reachability of a square grid of points within `radius_m` of the root, at rope height,
    in the root's frame: one row per point."""
    axis = np.arange(-radius_m, radius_m + 1e-9, spacing_m)
    points = [(x, y) for x in axis for y in axis if np.hypot(x, y) <= radius_m + 1e-9]
    rows = []
    with open_scene(config) as scene:
        scene.build(TRAINING_STATE.nodes(), (0.0, 0.0, 0.0))
        for x, y in points:
            scene.free_arm.set_joints(HOME)
            solution = scene.free_arm.solve(np.array([x, y, config.rope.radius_m]), 0.0)
            rows.append(
                {
                    "x_root_m": x,
                    "y_root_m": y,
                    "reachable": solution.error_m <= config.ik_tolerance_m,
                }
            )
    return pd.DataFrame(rows)
