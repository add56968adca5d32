"""Trajectory transfer by CPD: warp demonstrated gripper poses through z -> z + v(z).

The poses are carried as `tsmrpm.tps_transfer` carries them through a TPS f (Eq. 8-9 of
the paper), with f(z) = z + v(z) the map of a non-rigid CPD registration and J_f = I + dv/dz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tsmrpm._validation import as_config
from tsmrpm.cpd import CPDConfig, CPDRegistration, cpd
from tsmrpm.transfer import check_transfer, warp_lifted


@dataclass(frozen=True)
class CPDTransfer:
    """Result of `cpd_transfer`.

    Attributes
    ----------
    positions : (T, n) array
        Warped positions p' = p + v(p) (Eq. 8).
    rotations : (T, n, n) array or None
        Warped orientations R' = orth((I + dv/dz)(p) R) (Eq. 9), proper rotations; None when
        no rotations were given.
    registration : CPDRegistration
        The registration of the training cloud onto the test cloud.
    """

    positions: np.ndarray
    rotations: np.ndarray | None
    registration: CPDRegistration


def cpd_transfer(
    train_points,
    test_points,
    positions,
    rotations=None,
    config: CPDConfig = CPDConfig(),
    orthogonalization: str = "svd",
    approach_axis: int | None = None,
    registration: CPDRegistration | None = None,
) -> CPDTransfer:
    """Register `train_points` onto `test_points` by CPD and warp a demonstrated trajectory.

    The arguments are those of `tsmrpm.tps_transfer`, with a `CPDConfig`
    instead of an `RPMConfig` (CPD takes no fixed pairs).

    Parameters
    ----------
    train_points : (M, d) array
        The object at training, d = 2 or 3.
    test_points : (N, d) array
        The object at test.
    positions : (T, n) array
        Demonstrated gripper positions, n = d, or n = 3 for planar clouds (d = 2): the map is
        then lifted to (x, y, z) -> (f(x, y), z), with Jacobian blockdiag(J_f, 1), which suits
        a rope lying on a table and grippers moving above it.
    rotations : (T, n, n) array, optional
        Demonstrated gripper orientations (columns are the gripper's axes in the world).
    config : CPDConfig
        Settings of the registration.
    orthogonalization : {"svd", "cross"}
        orth() of Eq. (9): the nearest rotation, or keep the approach axis exactly.
    approach_axis : int
        The column of each rotation kept by "cross"; default the last (the gripper's z axis).
    registration : CPDRegistration, optional
        An existing registration of `train_points` onto `test_points` to warp through instead
        of computing one; `config` is then unused.
    """
    config = as_config(config, CPDConfig)
    if registration is not None and not isinstance(registration, CPDRegistration):
        raise TypeError(
            "Expected `registration` to be an instance of CPDRegistration, got "
            f"{type(registration).__name__}."
        )
    train_points, test_points, positions, rotations = check_transfer(
        train_points, test_points, positions, rotations, orthogonalization, approach_axis
    )
    if registration is None:
        registration = cpd(train_points, test_points, config)
    elif not (
        np.array_equal(registration.transform.centers, train_points)
        and registration.correspondence.shape == (len(train_points), len(test_points))
    ):
        raise ValueError(
            "Expected `registration` to register `train_points` onto `test_points`, got one of "
            f"{len(registration.transform.centers)} source points onto "
            f"{registration.correspondence.shape[1]} target points, or of other source points."
        )
    transform = registration.transform  # f(z) = z + v(z), J_f = I + dv/dz
    warped, warped_rotations = warp_lifted(
        transform, transform.jacobian, transform.dim, positions, rotations, orthogonalization,
        approach_axis,
    )  # fmt: skip
    return CPDTransfer(positions=warped, rotations=warped_rotations, registration=registration)
