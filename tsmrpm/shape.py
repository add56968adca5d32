"""Comparing final shapes, and checking that a plan does not overstretch the object."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tsmrpm._validation import as_config, as_points, as_real_array, as_scalar
from tsmrpm.rotations import best_rotation
from tsmrpm.rpm import RPMConfig, tps_rpm


def shape_distortion(a, b, config: RPMConfig = RPMConfig()) -> float:
    """The paper's shape distortion: the objective of Eq. (1) when registering `a` onto `b`.

    Parameters
    ----------
    a, b : (N, n) and (N', n) arrays
        Two shapes, e.g. the final training and final test rope.
    config : RPMConfig
        The registration's settings; the value depends on them.

    Returns
    -------
    float
        In the clouds' units squared (m^2 for the paper's schedule): the residual
        sum_ij m_ij |b_j - f(a_i)|^2 at the last temperature, plus lambda_final times the
        bending energy of f, plus T_final sum m log m (<= 0). It ignores rigid motion and most of
        a uniform scale (absorbed by f's affine part), grows with bending differences through the
        lambda term, and is near 0 for shapes equal up to a rigid motion. It is not a distance in
        millimetres: see `shape_rms_distance` for one.
    """
    config = as_config(config, RPMConfig)
    a = as_points(a, "a")
    return tps_rpm(a, as_points(b, "b", dim=a.shape[1]), config).objective


def shape_rms_distance(a, b) -> float:
    """RMS distance between two curves after the best rigid alignment of arc-length matches.

    Both curves (root first) are resampled at the nodes of `a`'s arc-length fractions, the second
    is rotated and translated onto the first (Kabsch), and the RMS distance of matched points is
    returned, in the curves' units. Reversed or rigidly moved copies of a curve are not treated
    as the same curve unless they are the same root first.
    """
    a = as_points(a, "a", min_points=2)
    b = as_points(b, "b", dim=a.shape[1], min_points=2)
    fractions = _arc_fractions(a)
    resampled = np.column_stack(
        [np.interp(fractions, _arc_fractions(b), b[:, k]) for k in range(b.shape[1])]
    )
    a_centred = a - a.mean(axis=0)
    b_centred = resampled - resampled.mean(axis=0)
    rotation = best_rotation(b_centred, a_centred, np.eye(len(a)))
    residual = a_centred - b_centred @ rotation.T
    return float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))


def _arc_fractions(curve: np.ndarray) -> np.ndarray:
    lengths = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    total = lengths.sum()
    if total <= 0:
        raise ValueError("Expected a curve of positive length.")
    return np.concatenate([[0.0], np.cumsum(lengths)]) / total


@dataclass(frozen=True)
class StretchCheck:
    """Result of `stretch_check`.

    Attributes
    ----------
    distances : (T,) array
        Distance between the two grippers at each frame.
    max_distance : float
        The largest distance along the whole motion.
    overstretched : bool
        Whether max_distance exceeds the length of object between the grippers.
    """

    distances: np.ndarray
    max_distance: float
    overstretched: bool


def stretch_check(root_positions, grasp_positions, length: float) -> StretchCheck:
    """Largest distance between two grippers and whether it exceeds `length` (the paper's test).

    Parameters
    ----------
    root_positions : (n,) or (T, n) array
        The gripper holding the root: fixed, or one position per frame.
    grasp_positions : (T, n) array
        The moving gripper's waypoints.
    length : float
        The rope length between the grippers (> 0), in the same units.

    The robot moves in straight lines between waypoints, so the gap between the grippers is an
    affine function of time on each leg and its norm is convex there: its maximum over the
    whole motion is attained at a waypoint, and checking the waypoints is exact.
    """
    grasp_positions = as_points(grasp_positions, "grasp_positions")
    dim = grasp_positions.shape[1]
    root_positions = as_real_array(root_positions, "root_positions")
    if root_positions.ndim == 1:
        root_positions = as_points(root_positions[None, :], "root_positions", dim=dim)
    else:
        root_positions = as_points(root_positions, "root_positions", dim=dim)
        if len(root_positions) != len(grasp_positions):
            raise ValueError(
                f"Expected `root_positions` to have shape (n,) or {grasp_positions.shape}, "
                f"got {root_positions.shape}."
            )
    as_scalar(length, "length", minimum=0.0, exclusive=True)
    distances = np.linalg.norm(grasp_positions - root_positions, axis=1)
    max_distance = float(distances.max())
    return StretchCheck(distances, max_distance, bool(max_distance > length))
