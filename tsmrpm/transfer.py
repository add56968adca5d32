"""Trajectory transfer by TPS-RPM: warp demonstrated gripper poses through f (Eq. 8-9)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tsmrpm._validation import as_array, as_config, as_points
from tsmrpm.rotations import check_orthogonalization, orthogonalize_checked
from tsmrpm.rpm import Registration, RPMConfig, tps_rpm


@dataclass(frozen=True)
class TPSTransfer:
    """Result of `tps_transfer`.

    Attributes
    ----------
    positions : (T, n) array
        Warped positions p' = f(p) (Eq. 8).
    rotations : (T, n, n) array or None
        Warped orientations R' = orth(J_f(p) R) (Eq. 9), proper rotations; None when no
        rotations were given.
    registration : Registration
        The registration of the training cloud onto the test cloud.
    """

    positions: np.ndarray
    rotations: np.ndarray | None
    registration: Registration


def tps_transfer(
    train_points,
    test_points,
    positions,
    rotations=None,
    config: RPMConfig = RPMConfig(),
    orthogonalization: str = "svd",
    approach_axis: int | None = None,
    fixed_pairs=None,
) -> TPSTransfer:
    """Register `train_points` onto `test_points` and warp a demonstrated trajectory.

    Parameters
    ----------
    train_points : (N, d) array
        The object at training, d = 2 or 3.
    test_points : (N', d) array
        The object at test.
    positions : (T, n) array
        Demonstrated gripper positions, n = d, or n = 3 for planar clouds (d = 2): f is then
        lifted to (x, y, z) -> (f(x, y), z), with Jacobian blockdiag(J_f, 1), which suits a
        rope lying on a table and grippers moving above it.
    rotations : (T, n, n) array, optional
        Demonstrated gripper orientations (columns are the gripper's axes in the world).
    config : RPMConfig
        Settings of the registration.
    orthogonalization : {"svd", "cross"}
        orth() of Eq. (9): the nearest rotation, or keep the approach axis exactly.
    approach_axis : int
        The column of each rotation kept by "cross"; default the last (the gripper's z axis).
    fixed_pairs : sequence of (i, j), optional
        Known correspondences passed to `tps_rpm`.
    """
    config = as_config(config, RPMConfig)
    train_points, test_points, positions, rotations = check_transfer(
        train_points, test_points, positions, rotations, orthogonalization, approach_axis
    )
    registration = tps_rpm(train_points, test_points, config, fixed_pairs=fixed_pairs)
    return warp_poses(registration, positions, rotations, orthogonalization, approach_axis)


def check_transfer(train_points, test_points, positions, rotations, orthogonalization,
                   approach_axis):  # fmt: skip
    """The arguments of a trajectory transfer (`tps_transfer`, `cpd_transfer`)
    as checked float arrays: (train_points, test_points, positions, rotations or None)."""
    train_points = as_points(train_points, "train_points")
    cloud_dim = train_points.shape[1]
    test_points = as_points(test_points, "test_points", dim=cloud_dim)
    positions = as_array(positions, "positions", (None, None))
    pose_dim = positions.shape[1]
    if pose_dim != cloud_dim and not (cloud_dim == 2 and pose_dim == 3):
        raise ValueError(
            f"Expected `positions` to have shape (T, {cloud_dim})"
            + (" or (T, 3)" if cloud_dim == 2 else "")
            + f" for {cloud_dim}D clouds, got {positions.shape}."
        )
    if rotations is not None:
        rotations = as_array(rotations, "rotations", (len(positions), pose_dim, pose_dim))
    check_orthogonalization(orthogonalization, approach_axis, pose_dim)
    return train_points, test_points, positions, rotations


def warp_poses(
    registration: Registration,
    positions: np.ndarray,
    rotations: np.ndarray | None = None,
    orthogonalization: str = "svd",
    approach_axis: int | None = None,
) -> TPSTransfer:
    """Warp checked poses through an existing registration (Eq. 8-9); see `tps_transfer`."""
    transform = registration.transform
    warped, warped_rotations = warp_lifted(
        lambda points: transform._values(points, "positions"),
        lambda points: transform._jacobians(points, "positions"),
        transform.dim, positions, rotations, orthogonalization, approach_axis,
    )  # fmt: skip
    return TPSTransfer(positions=warped, rotations=warped_rotations, registration=registration)


def warp_lifted(
    values, jacobians, dim: int, positions, rotations, orthogonalization, approach_axis
) -> tuple[np.ndarray, np.ndarray | None]:
    """Eq. (8-9) for checked poses through a map of `dim`-D points: `values(points)` and its
    `jacobians(points)`; coordinates beyond `dim` (z over a planar map) pass through."""
    planar = positions[:, :dim]
    warped = positions.copy()
    warped[:, :dim] = values(planar)  # Eq. (8): p' = f(p)
    if rotations is None:
        return warped, None
    lifted = np.tile(np.eye(positions.shape[1]), (len(positions), 1, 1))
    lifted[:, :dim, :dim] = jacobians(planar)
    frames = lifted @ rotations  # Eq. (9): J_f R, then orth()
    if not np.all(np.isfinite(frames)):
        raise ValueError(
            "Expected `rotations` whose warped frames J R are finite; their entries reach "
            f"{np.abs(rotations).max():.3g}."
        )
    return warped, orthogonalize_checked(frames, orthogonalization, approach_axis)
