"""The transfer methods a sweep compares, and the plans they produce from a demonstration.

Methods that use the same Cartesian registration (TPS-RPM and the Cartesian TSM-RPM, Eq. 13)
share one registration per test scene; each method's `registration_s` is that registration's
time plus its own transfer, i.e. what the method alone would have cost.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from tsmrpm import RPMConfig, tps_rpm, tsm_transfer
from tsmrpm.transfer import warp_poses


@dataclass(frozen=True)
class Method:
    """A row-producing method: `transfer` is "tps" (Eq. 8-9) or "tsm" (Eq. 10-13)."""

    name: str
    transfer: str
    anchored: bool = False  # the roots are known to correspond: fixed_pairs=[(0, 0)]
    variant: str = "cartesian"  # TSM-RPM's mapping: "cartesian" (Eq. 13) or "tangent" (Eq. 10)


METHODS = {
    method.name: method
    for method in (
        Method("tps-rpm", "tps"),
        Method("tsm-rpm", "tsm"),
        Method("tps-rpm-anchored", "tps", anchored=True),
        Method("tsm-rpm-anchored", "tsm", anchored=True),
        Method("tsm-rpm-tangent", "tsm", variant="tangent"),
    )
}


@dataclass(frozen=True)
class Plan:
    """What a method tells the robot: which node to grasp and where to take it.

    Attributes
    ----------
    grasp_index : int
        Index into the observed cloud of the node the free arm grasps.
    waypoints : (T, 3) array
        The free TCP's positions, one per demonstration frame.
    yaws : (T,) array
        The free gripper's yaw about the vertical at each waypoint.
    registration_s : float
        Seconds of registration and transfer.
    """

    grasp_index: int
    waypoints: np.ndarray
    yaws: np.ndarray
    registration_s: float


def make_plans(methods, demo, observed: np.ndarray, config: RPMConfig) -> dict[str, Plan]:
    """A plan per method name for the observed test cloud (planar, root first)."""
    train = demo.nodes[:, :, :2]
    registrations = {}
    plans = {}
    for name in methods:
        method = METHODS[name]
        pairs = [(0, 0)] if method.anchored else None
        shared = method.transfer == "tps" or method.variant == "cartesian"
        if shared and method.anchored not in registrations:
            started = time.perf_counter()
            registration = tps_rpm(train[0], observed, config, fixed_pairs=pairs)
            registrations[method.anchored] = (registration, time.perf_counter() - started)
        started = time.perf_counter()
        if method.transfer == "tps":
            registration, seconds = registrations[method.anchored]
            warped = warp_poses(registration, demo.tcp_positions, demo.tcp_rotations)
            waypoints = warped.positions
            yaws = np.arctan2(warped.rotations[:, 1, 0], warped.rotations[:, 0, 0])
            grasp = int(np.argmin(np.linalg.norm(observed - waypoints[0, :2], axis=1)))
        else:
            registration, seconds = registrations.get(method.anchored, (None, 0.0))
            transfer = tsm_transfer(
                train,
                observed,
                demo.grasp_index,
                config=replace(config, rotation_starts=1),  # used by the tangent variant only
                variant=method.variant,
                fixed_pairs=pairs if registration is None else None,
                registration=registration,
            )
            heights = demo.tcp_positions[:, 2:]
            waypoints = np.hstack([transfer.positions, heights])
            yaws = np.arctan2(transfer.rotations[:, 1, 0], transfer.rotations[:, 0, 0])
            grasp = transfer.grasp_index
        seconds += time.perf_counter() - started
        plans[name] = Plan(grasp, waypoints, _unwrapped(yaws), seconds)
    return plans


def max_gripper_distance(plan: Plan, observed: np.ndarray) -> float:
    """The largest distance between the grippers along the plan as the robot moves it: the
    root gripper holds the observed root, the free one goes in straight lines from the grasp
    node through the waypoints. The distance is convex along each line, so the largest is at a
    waypoint (or the grasp)."""
    height = plan.waypoints[0, 2]
    root = np.r_[observed[0], height]
    path = np.vstack([np.r_[observed[plan.grasp_index], height], plan.waypoints])
    return float(np.linalg.norm(path - root, axis=1).max())


def _unwrapped(yaws: np.ndarray) -> np.ndarray:
    return np.unwrap(np.asarray(yaws, dtype=float))
