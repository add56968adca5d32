"""The transfer methods a sweep compares, and the plans they produce from a demonstration.

Methods that use the same Cartesian registration (TPS-RPM and the Cartesian TSM-RPM, Eq. 13)
share one registration per test scene; each method's `registration_s` is that registration's
time plus its own transfer, i.e. what the method alone would have cost.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from tsmrpm_bench.demonstration import Demonstration

from tsmrpm import Registration, RPMConfig, tps_rpm, tsm_transfer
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


def make_plans(
    methods: tuple[str, ...], demo: Demonstration, observed: np.ndarray, config: RPMConfig
) -> dict[str, Plan | Exception]:
    """A plan per method name for the observed test cloud (N', 2), root first; a method that
    fails gets the exception instead, and the others still get their plans."""
    train = demo.nodes[:, :, :2]
    registrations: dict[bool, tuple[Registration, float] | Exception] = {}
    plans: dict[str, Plan | Exception] = {}
    for name in methods:
        method = METHODS[name]
        pairs = [(0, 0)] if method.anchored else None
        shared = method.transfer == "tps" or method.variant == "cartesian"
        if shared and method.anchored not in registrations:
            started = time.perf_counter()
            try:
                registration = tps_rpm(train[0], observed, config, fixed_pairs=pairs)
                registrations[method.anchored] = (registration, time.perf_counter() - started)
            except Exception as error:  # noqa: BLE001 - every method sharing it fails
                registrations[method.anchored] = error
        try:
            plans[name] = _plan(method, demo, observed, config, registrations)
        except Exception as error:  # noqa: BLE001 - the method fails, the trial goes on
            plans[name] = error
    return plans


def _plan(method: Method, demo, observed, config, registrations) -> Plan:
    pairs = [(0, 0)] if method.anchored else None
    shared = registrations.get(method.anchored, (None, 0.0))
    if isinstance(shared, Exception):
        raise shared
    registration, seconds = shared
    started = time.perf_counter()
    if method.transfer == "tps":
        warped = warp_poses(registration, demo.tcp_positions, demo.tcp_rotations)
        waypoints = warped.positions
        yaws = np.arctan2(warped.rotations[:, 1, 0], warped.rotations[:, 0, 0])
        grasp = int(np.argmin(np.linalg.norm(observed - waypoints[0, :2], axis=1)))
    else:
        transfer = tsm_transfer(
            demo.nodes[:, :, :2],
            observed,
            demo.grasp_index,
            config=replace(config, rotation_starts=1),  # used by the tangent variant only
            variant=method.variant,
            fixed_pairs=pairs if registration is None else None,
            registration=registration,
        )
        waypoints = np.hstack([transfer.positions, demo.tcp_positions[:, 2:]])
        yaws = np.arctan2(transfer.rotations[:, 1, 0], transfer.rotations[:, 0, 0])
        grasp = transfer.grasp_index
    seconds += time.perf_counter() - started
    return Plan(grasp, waypoints, np.unwrap(yaws), seconds)


def max_gripper_distance(root: np.ndarray, grasp: np.ndarray, waypoints: np.ndarray) -> float:
    """The largest distance between the grippers along a plan as the robot moves it.

    Parameters
    ----------
    root : (2,) array
        Where the root gripper holds the rope (it holds still).
    grasp : (2,) array
        The rope node the free gripper grasps, where its path starts.
    waypoints : (T, 3) array
        The free gripper's waypoints, reached in straight lines. The distance is convex along
        each line, so the largest is at a waypoint or at the grasp.
    """
    height = waypoints[0, 2]
    path = np.vstack([np.r_[grasp, height], waypoints])
    return float(np.linalg.norm(path - np.r_[root, height], axis=1).max())
