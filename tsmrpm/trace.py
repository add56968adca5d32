"""Tracing a rope in an unordered point cloud, and the distance between two polylines.

`trace_rope` walks the cloud from the held root, one step at a time, towards the centroid of
the points ahead of it (a direction-constrained walk, as in the skeleton tracers of cable
and wire perception, e.g. Keipour, Bandari and Schaal, "Deformable one-dimensional object
detection for routing and manipulation", RA-L 2022), bridging hidden stretches along its
heading and turning sharp corners at their tip, then resamples the walk to the rope's nodes
at equal arc lengths.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from tsmrpm._validation import as_array, as_count, as_points, as_scalar
from tsmrpm.tsm import MAX_NODES, resample_curve

# The walk's step is length / WALK_STEPS (1 cm on a 40 cm rope), whatever `nodes`.
WALK_STEPS = 40
# Default widest hidden stretch bridged, and farthest root from the cloud, in walk steps.
DEFAULT_GAP_STEPS = 5
# Half-angle of the cone searched ahead at each step.
AHEAD_CONE_DEG = 60.0
# Half-angle of the cone in which points beyond a hidden stretch are looked for.
GAP_CONE_DEG = 30.0
# Fewest points of the cloud at distinct places (in distinct cubes of a third of a step) that
# the walk traces: one alone gives only a direction from the root, or none, where a straight
# rope would be made up. The shipped camera configs' clouds have 136 or more.
MIN_TRACE_POINTS = 2


def trace_rope(cloud, root, length, nodes: int = 21, *, max_gap=None) -> np.ndarray:
    """The rope's nodes, ordered from its root, traced in an unordered cloud of its surface.

    Parameters
    ----------
    cloud : (M, D) array, D = 2 or 3
        Points on the rope, in any order: noisy, spread across its width (a tube's surface seen
        from one side), with hidden stretches.
    root : (D,) array
        Where the rope starts (its held end), within `max_gap` of some point of the cloud.
    length : float
        The rope's length, in the cloud's units.
    nodes : int
        How many nodes to return, 2 to 10,000: both ends and the joints of `nodes - 1` equal
        segments.
    max_gap : float, optional
        The widest hidden stretch the walk bridges along its heading, and the farthest the
        root may be from the cloud; default length / 8 (5 cm for a 40 cm rope).

    Returns
    -------
    (nodes, D) array
        Node 0 is `root`; consecutive nodes are length / (nodes - 1) apart along the traced
        curve, which is `length` long (the chords between nodes are shorter where it bends).
        Where the cloud ends before the length is reached
        (the free end hidden, or a gap wider than `max_gap`), the rest continues straight along
        the last traced heading.

    Raises
    ------
    ValueError
        For a non-finite cloud, one of fewer than `MIN_TRACE_POINTS` (2) points at distinct
        places (length / 120 apart, a third of the walk's step), shapes that do not match, a
        non-positive length or `max_gap`, `nodes` out of range, or a root farther than
        `max_gap` from every point.
    """
    cloud = as_points(cloud, "cloud")
    dim = cloud.shape[1]
    root = as_array(root, "root", (dim,))
    length = as_scalar(length, "length", minimum=0.0, exclusive=True)
    nodes = as_count(nodes, "nodes", 2, MAX_NODES)
    step = length / WALK_STEPS
    if max_gap is None:
        max_gap = DEFAULT_GAP_STEPS * step
    max_gap = as_scalar(max_gap, "max_gap", minimum=0.0, exclusive=True)
    nearest = float(np.min(np.linalg.norm(cloud - root, axis=1)))
    if nearest > max_gap:
        raise ValueError(
            f"Expected `root` within `max_gap` = {max_gap:.3g} of the cloud, got {nearest:.3g} "
            "from its nearest point: the trace starts at the root."
        )
    points = _voxel_means(cloud, step / 3.0)
    if len(points) < MIN_TRACE_POINTS:
        raise ValueError(
            f"Expected `cloud` to have at least {MIN_TRACE_POINTS} points at distinct places "
            f"(length / {3 * WALK_STEPS} = {step / 3.0:.3g} apart) to trace a rope in, got "
            f"{len(points)}."
        )
    walked = _walk(points, root, step, length, max_gap)
    return resample_curve(walked, nodes)


def _voxel_means(cloud: np.ndarray, voxel: float) -> np.ndarray:
    """The mean of the points in each occupied cube of side `voxel`: an even density."""
    cells = np.floor((cloud - cloud.min(axis=0)) / voxel).astype(np.int64)
    _, cell_of, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    cell_of = cell_of.reshape(-1)
    sums = np.zeros((len(counts), cloud.shape[1]))
    np.add.at(sums, cell_of, cloud)
    return sums / counts[:, None]


def _unit(vector: np.ndarray) -> np.ndarray | None:
    norm = float(np.linalg.norm(vector))
    return vector / norm if norm > 0.0 else None


def _walk(
    points: np.ndarray, root: np.ndarray, step: float, length: float, max_gap: float
) -> np.ndarray:
    """A polyline from `root`, `length` long: each step heads for the centroid of the unvisited
    points ahead, within a cone about the heading; a hidden stretch is bridged straight, a
    sharp corner is walked to its tip and turned; past the cloud's end it goes on straight."""
    tree = cKDTree(points)
    visited = np.zeros(len(points), dtype=bool)
    heading = _initial_heading(points, tree, root, step + max_gap)
    chain, headings, spreads = [root], [heading], []
    walked, last_supported = 0.0, 0  # index in `chain` of the last point the cloud supported
    while walked < length:
        here, heading = chain[-1], headings[-1]
        if len(chain) > 1:  # what lies within a step behind is rope already walked
            visited[tree.query_ball_point(chain[-2], step)] = True
        target = _ahead(points, tree, visited, here, heading, step, 1.5 * step, AHEAD_CONE_DEG)
        if target is not None:
            spreads.append(_spread(points, tree, here, target, step))
        elif not _rope_ahead(points, tree, visited, here, heading, max_gap):
            tip = _tip(points, tree, here, heading, step, spreads)
            if tip is not None:
                chain.append(tip)
                headings.append(heading)
                walked += float(np.linalg.norm(tip - here))
                here = tip
            visited[tree.query_ball_point(here, 1.5 * step)] = True  # the corner's blob
            target = _nearest_unvisited(points, tree, visited, here, step, max_gap)
        new_heading = None if target is None else _unit(target - here)
        if new_heading is None:
            if float(np.linalg.norm(here - chain[last_supported])) + step > max_gap:
                break
            new_heading = _unit(np.mean(headings[-3:], axis=0))
            if new_heading is None:
                new_heading = heading
        else:
            last_supported = len(chain)
        chain.append(here + step * new_heading)
        headings.append(new_heading)
        walked += step
    # Unsupported steps at the end give way to a straight continuation of the last heading.
    del chain[last_supported + 1 :]
    walked = float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1))) if len(chain) > 1 else 0
    chain.append(chain[-1] + (length - walked + step) * headings[last_supported])
    return _cut(np.asarray(chain), length)


def _initial_heading(
    points: np.ndarray, tree: cKDTree, root: np.ndarray, radius: float
) -> np.ndarray:
    """From the root towards the centroid of the points near it (the rope leaves the root)."""
    near = points[tree.query_ball_point(root, radius)] - root
    heading = _unit(near.mean(axis=0))
    if heading is None:  # the root is the centroid: head for the farthest point near it
        heading = _unit(near[np.argmax(np.linalg.norm(near, axis=1))])
    return np.eye(len(root))[0] if heading is None else heading


def _spread(
    points: np.ndarray, tree: cKDTree, here: np.ndarray, target: np.ndarray, step: float
) -> float:
    """RMS distance of the points within a step of the segment's middle from its line."""
    direction = _unit(target - here)
    near = points[tree.query_ball_point(0.5 * (here + target), step)] - here
    if direction is None or len(near) == 0:
        return 0.0
    across = near - np.outer(near @ direction, direction)
    return float(np.sqrt(np.mean(np.sum(across**2, axis=1))))


def _tip(
    points: np.ndarray,
    tree: cKDTree,
    here: np.ndarray,
    heading: np.ndarray,
    step: float,
    spreads: list[float],
) -> np.ndarray | None:
    """Where the centreline ends ahead at a corner: the farthest point ahead (the rope's
    surface), less its half-width, sqrt(3) times the RMS spread across it (the spread of
    points uniform across the width, as a camera above sees a tube)."""
    near = points[tree.query_ball_point(here, 1.5 * step)] - here
    if len(near) == 0:
        return None
    half_width = math.sqrt(3.0) * float(np.median(spreads)) if spreads else 0.0
    reach = float(np.max(near @ heading)) - half_width
    return here + reach * heading if reach > 0.0 else None


def _cut(chain: np.ndarray, length: float) -> np.ndarray:
    """The polyline `chain` cut at arc length `length` (it is at least that long)."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))])
    last = int(np.searchsorted(arc, length))
    end = np.array([np.interp(length, arc, axis) for axis in chain.T])
    return np.vstack([chain[:last], end])


def _rope_ahead(
    points: np.ndarray,
    tree: cKDTree,
    visited: np.ndarray,
    here: np.ndarray,
    heading: np.ndarray,
    max_gap: float,
) -> bool:
    """Whether unvisited points lie ahead within `max_gap`, within GAP_CONE_DEG of `heading`:
    a hidden stretch to bridge rather than a corner to turn."""
    near = np.asarray(tree.query_ball_point(here + 0.5 * max_gap * heading, 0.75 * max_gap))
    near = near[~visited[near]] if near.size else near
    if near.size == 0:
        return False
    offsets = points[near] - here
    cosine = np.cos(np.radians(GAP_CONE_DEG)) * np.linalg.norm(offsets, axis=1)
    return bool(np.any(offsets @ heading > cosine))


def _nearest_unvisited(
    points: np.ndarray,
    tree: cKDTree,
    visited: np.ndarray,
    here: np.ndarray,
    step: float,
    max_gap: float,
) -> np.ndarray | None:
    """At a corner: the centroid of the unvisited points within a step of the nearest one
    (within `max_gap`), in any direction; None when there is none."""
    near = np.asarray(tree.query_ball_point(here, max_gap), dtype=np.int64)
    near = near[~visited[near]] if near.size else near
    if near.size == 0:
        return None
    distances = np.linalg.norm(points[near] - here, axis=1)
    return points[near[distances <= distances.min() + step]].mean(axis=0)


def _ahead(
    points: np.ndarray,
    tree: cKDTree,
    visited: np.ndarray,
    here: np.ndarray,
    heading: np.ndarray,
    step: float,
    outer: float,
    cone_deg: float,
) -> np.ndarray | None:
    """The centroid of the unvisited points half a step to `outer` from `here` within `cone_deg`
    of `heading`, or None. The shell puts the centroid about one step ahead, on the centreline,
    when `outer` is 1.5 steps."""
    near = np.asarray(tree.query_ball_point(here, outer), dtype=np.int64)
    near = near[~visited[near]]
    if near.size == 0:
        return None
    offsets = points[near] - here
    distances = np.linalg.norm(offsets, axis=1)
    inside = (distances > 0.5 * step) & (
        offsets @ heading > np.cos(np.radians(cone_deg)) * distances
    )
    if not inside.any():
        return None
    return points[near[inside]].mean(axis=0)


def polyline_distance(a, b) -> float:
    """The symmetric mean point-to-polyline distance between two polylines.

    The mean over the vertices of `a` of their distance to the polyline `b`, and the mean over
    the vertices of `b` of their distance to `a`, averaged: the tracking error of TrackDLO
    (Xiang, Dinkel, Zhao, Liu and Bretl, RA-L 2023), in the points' units.

    Parameters
    ----------
    a, b : (N, D) and (N', D) arrays, N, N' >= 2, D = 2 or 3
        The polylines' vertices in order.
    """
    a = as_points(a, "a", min_points=2)
    b = as_points(b, "b", dim=a.shape[1], min_points=2)
    return 0.5 * (_mean_distance_to(a, b) + _mean_distance_to(b, a))


def _mean_distance_to(vertices: np.ndarray, polyline: np.ndarray) -> float:
    starts, along_segment = polyline[:-1], np.diff(polyline, axis=0)
    squared = np.einsum("kd,kd->k", along_segment, along_segment)
    offsets = vertices[:, None, :] - starts[None, :, :]
    where = np.einsum("mkd,kd->mk", offsets, along_segment) / np.where(squared > 0, squared, 1.0)
    where = np.clip(where, 0.0, 1.0)
    gaps = offsets - where[:, :, None] * along_segment[None, :, :]
    return float(np.mean(np.min(np.linalg.norm(gaps, axis=2), axis=1)))
