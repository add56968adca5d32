"""The knot type of a rope: the unknot, the trefoil, the figure-eight knot, or another knot.

An open rope is closed far outside itself, as knot theory closes an open curve: both ends go on
radially from the centroid to a sphere ten times the rope's radius and are joined by an arc on
that sphere. The closed polygon is projected along a fixed generic direction, and the
diagram's crossings, with over and under from the heights along that direction, give the
Alexander polynomial (Alexander, "Topological invariants of knots and links", Trans. AMS 30,
1928), computed exactly from the Alexander matrix of the diagram's Wirtinger presentation by
Fox's free calculus (Fox, "Free differential calculus II", Ann. Math. 59, 1954; Crowell and
Fox, "Introduction to Knot Theory", 1963, ch. VII-VIII). The polynomial tells the unknot (1),
the trefoil (t^2 - t + 1, either handedness) and the figure-eight knot (t^2 - 3t + 1) from
every knot of fewer than eight crossings, and from the (2, 5) torus knot that shares the
figure-eight's determinant.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from tsmrpm._validation import as_points

# Normalised Alexander polynomials (coefficients from t^0 up, up to +-t^k) and their knots.
KNOT_TYPES = {(1,): "unknot", (1, -1, 1): "trefoil", (1, -3, 1): "figure-eight"}
# The sphere an open rope is closed on, in radii of the rope about its centroid.
CLOSURE_RADIUS = 10.0
# Segments of the arc joining the ends on that sphere.
CLOSURE_ARC_SEGMENTS = 8
# In radii: a projection with a vertex this close to another segment's image, two crossings
# this close along a segment, or strands this close in height at a crossing, is degenerate;
# consecutive points this close are refused (the loop task's ropes have them 0.067 radii
# apart at the least: 2 cm segments in 30 cm).
GENERIC_TOLERANCE = 1e-6
# Projection directions tried in turn, from 12 degrees off the z axis (the view down on a
# table) over the upper hemisphere, at golden-angle azimuths.
PROJECTIONS = 24


def knot_type(points, closed: bool = False) -> str:
    """The knot a rope's polyline ties: "unknot", "trefoil", "figure-eight" or "other".

    Parameters
    ----------
    points : (N, 3) array, N >= 4
        The polyline's vertices in order (a rope's nodes, root first), in any units.
    closed : bool
        Whether the last point joins the first. An open rope (the default) is closed far
        outside itself: its ends go on radially from the points' centroid to a sphere
        `CLOSURE_RADIUS` times the largest distance of a point from the centroid, and are
        joined along that sphere.

    Returns
    -------
    str
        "unknot", "trefoil" (either mirror image), "figure-eight", or "other" for any other
        Alexander polynomial (the (2, 5) torus knot, 5_2, a granny knot, ...). The answer
        does not depend on the curve's position, orientation or units.

    Raises
    ------
    ValueError
        For `points` not of shape (N, 3), with fewer than 4 points or a non-finite entry, all
        at one place, or with two consecutive points that coincide (within 1e-6 of the
        curve's radius; a closed curve may repeat its first point at the end), for a `closed`
        that is not a bool, or for a curve that passes through itself (within 1e-6 of its
        radius; a flat curve that crosses itself has no over and under), or an open rope
        whose closure passes through it.
    """
    points = as_points(points, "points", dim=3, min_points=4)
    if not isinstance(closed, bool | np.bool_):
        raise ValueError(f"Expected `closed` to be True or False, got {closed!r}.")
    curve = _normalised_polygon(points, bool(closed))
    polynomial = _alexander_polynomial(curve)
    if polynomial is None:
        what = "a curve that does not" if closed else "a rope whose closure does not"
        raise ValueError(
            f"Expected `points` to be {what} pass through itself: in every projection tried, "
            "two strands cross at one height, or a vertex lies on another segment, within "
            f"{GENERIC_TOLERANCE:g} of the curve's radius, or two crossings meet."
        )
    return KNOT_TYPES.get(polynomial, "other")


def _normalised_polygon(points: np.ndarray, closed: bool) -> np.ndarray:
    """The closed polygon, centred on the points' centroid in units of their largest distance
    from it; an open rope with its closure appended. ValueError for points all at one place
    or consecutive points that coincide (a closed curve's repeated first point is dropped)."""
    centred = points - points.mean(axis=0)
    radius = float(np.max(np.linalg.norm(centred, axis=1)))
    if radius == 0.0:
        raise ValueError("Expected `points` to be a curve, got every point at one place.")
    curve = centred / radius
    if closed and np.linalg.norm(curve[-1] - curve[0]) <= GENERIC_TOLERANCE:
        curve = curve[:-1]  # the first point repeated at the end
    steps = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    if np.any(steps <= GENERIC_TOLERANCE):
        first = int(np.argmax(steps <= GENERIC_TOLERANCE))
        raise ValueError(
            f"Expected `points` to have no two consecutive points that coincide, got points "
            f"{first} and {first + 1} within {GENERIC_TOLERANCE:g} of the curve's radius "
            f"({radius:.3g}) of each other."
        )
    if closed:
        return curve
    return np.vstack([curve, CLOSURE_RADIUS * _closure_arc(curve)])


def _closure_arc(rope: np.ndarray) -> np.ndarray:
    """Unit directions from the free end to the root along a great circle: the end's radial
    direction first, the root's last."""
    end, start = _outward(rope[-1], rope[-1] - rope[-2]), _outward(rope[0], rope[0] - rope[1])
    middle = end + start
    if np.linalg.norm(middle) < GENERIC_TOLERANCE:  # opposite ends: any great circle will do
        middle = np.cross(end, np.eye(3)[np.argmin(np.abs(end))])
    middle /= np.linalg.norm(middle)
    fractions = np.linspace(0.0, 1.0, CLOSURE_ARC_SEGMENTS // 2 + 1)[:, None]
    arc = np.vstack(
        [
            (1.0 - fractions) * end + fractions * middle,
            (1.0 - fractions[1:]) * middle + fractions[1:] * start,
        ]
    )
    return arc / np.linalg.norm(arc, axis=1, keepdims=True)


def _outward(point: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """The unit radial direction at an end, or its tangent where the end is at the centroid."""
    norm = float(np.linalg.norm(point))
    if norm > GENERIC_TOLERANCE:
        return point / norm
    return tangent / np.linalg.norm(tangent)


def _projection_frames(count: int = PROJECTIONS) -> np.ndarray:
    """(count, 3, 3) right-handed frames: rows e1, e2 span the image plane, row 3 is the view
    direction, whose component is a point's height."""
    golden_angle = math.pi * (3.0 - math.sqrt(5.0))
    frames = np.empty((count, 3, 3))
    for index in range(count):
        height = 1.0 - (index + 0.5) / count
        azimuth = 0.5 + index * golden_angle
        across = math.sqrt(1.0 - height**2)
        view = np.array([across * math.cos(azimuth), across * math.sin(azimuth), height])
        first = np.cross(view, [1.0, 0.0, 0.0])
        first /= np.linalg.norm(first)
        frames[index] = [first, np.cross(view, first), view]
    return frames


_FRAMES = _projection_frames()


def _alexander_polynomial(curve: np.ndarray) -> tuple[int, ...] | None:
    """The closed polygon's Alexander polynomial, coefficients from t^0 up, normalised up to
    +-t^k (lowest coefficient positive), from the first generic projection; None if there is
    none."""
    for frame in _FRAMES:
        diagram = _diagram(curve, frame)
        if diagram is not None:
            return _normalised(_determinant_polynomial(*_alexander_matrix(*diagram)))
    return None


def _diagram(curve: np.ndarray, frame: np.ndarray):
    """The crossings of the polygon's projection by `frame`, or None where it is degenerate.

    Returns (over_arcs, in_arcs, out_arcs, signs), one entry per crossing: the arc (the stretch
    between two undercrossings, numbered along the curve) passing over, the arcs entering and
    leaving under it, and the crossing's sign.
    """
    image, heights = curve @ frame[:2].T, curve @ frame[2]
    directions = np.roll(image, -1, axis=0) - image
    found = _crossings(image, directions)
    if found is None:
        return None
    first, second, along_first, along_second = found
    count, crossings = len(curve), len(first)
    if crossings == 0:
        return (np.zeros(0, dtype=int),) * 4

    def height(segment, fraction):
        return (1.0 - fraction) * heights[segment] + fraction * heights[(segment + 1) % count]

    gaps = height(first, along_first) - height(second, along_second)
    if np.any(np.abs(gaps) < GENERIC_TOLERANCE):  # the strands (nearly) meet: no over or under
        return None
    first_over = gaps > 0
    over, under = np.where(first_over, first, second), np.where(first_over, second, first)
    signs = np.sign(_cross(directions[over], directions[under])).astype(int)
    # Walk the curve: each undercrossing ends one arc and starts the next (arc 0 runs over the
    # curve's first vertex).
    order = np.lexsort((np.r_[along_first, along_second], np.r_[first, second]))
    is_under = np.r_[~first_over, first_over][order]
    crossing_of = np.r_[np.arange(crossings), np.arange(crossings)][order]
    arc = (np.cumsum(is_under) - is_under) % crossings
    over_arcs, in_arcs, out_arcs = (np.empty(crossings, dtype=int) for _ in range(3))
    over_arcs[crossing_of[~is_under]] = arc[~is_under]
    in_arcs[crossing_of[is_under]] = arc[is_under]
    out_arcs[crossing_of[is_under]] = (arc[is_under] + 1) % crossings
    return over_arcs, in_arcs, out_arcs, signs


def _crossings(image: np.ndarray, directions: np.ndarray):
    """The pairs of segments (first < second) whose images cross, and the fractions along
    each where they do; None where a vertex lies within GENERIC_TOLERANCE of another segment's
    image, a segment folds back over its neighbour, or two crossings on a segment coincide."""
    count = len(image)
    if _folds_back(image, directions):
        return None
    first, second = np.triu_indices(count, k=2)
    keep = (second - first) < count - 1  # the last segment and the first share a vertex
    first, second = first[keep], second[keep]
    # Only segments whose images' bounding boxes (widened by the tolerance) overlap can meet.
    ends = image + directions
    low = np.minimum(image, ends) - GENERIC_TOLERANCE
    high = np.maximum(image, ends) + GENERIC_TOLERANCE
    near = np.all((low[first] <= high[second]) & (low[second] <= high[first]), axis=1)
    first, second = first[near], second[near]
    for vertex_of, segment in ((first, second), (second, first)):
        for vertices in (image, ends):
            gaps = _distance_to_segments(vertices[vertex_of], image[segment], directions[segment])
            if np.any(gaps < GENERIC_TOLERANCE):
                return None
    # Both segments' vertices are off the other's image: where the lines meet is well defined.
    offsets = image[second] - image[first]
    denominators = _cross(directions[first], directions[second])
    with np.errstate(divide="ignore", invalid="ignore"):
        along_first = _cross(offsets, directions[second]) / denominators
        along_second = _cross(offsets, directions[first]) / denominators
    crossing = (along_first > 0) & (along_first < 1) & (along_second > 0) & (along_second < 1)
    first, second = first[crossing], second[crossing]
    along_first, along_second = along_first[crossing], along_second[crossing]
    segments, along = np.r_[first, second], np.r_[along_first, along_second]
    order = np.lexsort((along, segments))
    places = along[order] * np.linalg.norm(directions, axis=1)[segments[order]]
    same_segment = segments[order][1:] == segments[order][:-1]
    if np.any(same_segment & (np.diff(places) < GENERIC_TOLERANCE)):
        return None
    return first, second, along_first, along_second


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _distance_to_segments(points, starts, directions) -> np.ndarray:
    """Distance of each point from its segment, starts[k] + [0, 1] * directions[k]."""
    squared = np.einsum("kd,kd->k", directions, directions)
    fraction = np.einsum("kd,kd->k", points - starts, directions)
    fraction = np.clip(fraction / np.where(squared > 0, squared, 1.0), 0.0, 1.0)
    return np.linalg.norm(points - starts - fraction[:, None] * directions, axis=1)


def _folds_back(image: np.ndarray, directions: np.ndarray) -> bool:
    """Whether a segment's image doubles back over its neighbour's, beyond their shared vertex."""
    lengths = np.linalg.norm(directions, axis=1)
    following_start, following = np.roll(image, -1, axis=0), np.roll(directions, -1, axis=0)
    # The next segment's far end on this one, and this one's start on the next.
    back = _distance_to_segments(np.roll(image, -2, axis=0), image, directions)
    ahead = _distance_to_segments(image, following_start, following)
    return bool(
        np.any((back < GENERIC_TOLERANCE) & (np.roll(lengths, -1) >= GENERIC_TOLERANCE))
        or np.any((ahead < GENERIC_TOLERANCE) & (lengths >= GENERIC_TOLERANCE))
    )


def _alexander_matrix(over_arcs, in_arcs, out_arcs, signs):
    """The Alexander matrix A(t) = constant + t * linear, crossings by arcs, less its last row
    and column.

    A crossing where arc i passes under arc k into arc j relates the Wirtinger generators by
    x_j = x_k^e x_i x_k^-e, e its sign; the Fox derivatives of that relation, abelianised to t
    (and multiplied by -t for e = -1), give the row: 1 - t for k, and t for i and -1 for j
    (e = +1) or -1 for i and t for j (e = -1).
    """
    crossings = len(signs)
    constant = np.zeros((crossings, crossings), dtype=np.int64)
    linear = np.zeros((crossings, crossings), dtype=np.int64)
    rows = np.arange(crossings)
    positive = signs > 0
    np.add.at(constant, (rows, over_arcs), 1)
    np.add.at(linear, (rows, over_arcs), -1)
    np.add.at(linear, (rows[positive], in_arcs[positive]), 1)
    np.add.at(constant, (rows[positive], out_arcs[positive]), -1)
    np.add.at(constant, (rows[~positive], in_arcs[~positive]), -1)
    np.add.at(linear, (rows[~positive], out_arcs[~positive]), 1)
    return constant[:-1, :-1], linear[:-1, :-1]


def _determinant_polynomial(constant: np.ndarray, linear: np.ndarray) -> list[int]:
    """The integer coefficients of det(constant + t * linear), from t^0 up, exactly.

    The determinant is evaluated at size + 1 integers modulo primes near 2^31, interpolated
    modulo each, and the coefficients recovered by the Chinese remainder theorem; enough primes
    are taken that their product exceeds twice Hadamard's bound on a coefficient (the bound on
    |det A(t)| for |t| = 1, which bounds every coefficient by Parseval).
    """
    size = len(constant)
    if size == 0:
        return [1]
    row_bounds = np.sum((np.abs(constant) + np.abs(linear)) ** 2, axis=1)
    bound_bits = 0.5 * float(np.sum(np.log2(np.maximum(row_bounds, 1)))) + 2.0
    primes = _primes(max(1, math.ceil(bound_bits / 30.9)))
    points = np.arange(2, size + 3, dtype=np.int64)
    moduli = np.repeat(np.array(primes, dtype=np.int64), len(points))
    values = np.tile(points, len(primes))
    batch = (constant[None] + values[:, None, None] * linear[None]) % moduli[:, None, None]
    determinants = _determinants_modulo(batch, moduli).reshape(len(primes), len(points))
    residues = [
        _interpolate_modulo(points.tolist(), row.tolist(), prime)
        for row, prime in zip(determinants, primes, strict=True)
    ]
    modulus = math.prod(primes)
    coefficients = []
    for column in zip(*residues, strict=True):
        value = 0
        for residue, prime in zip(column, primes, strict=True):
            rest = modulus // prime
            value += residue * rest * pow(rest, -1, prime)
        value %= modulus
        coefficients.append(value - modulus if value > modulus // 2 else value)
    return coefficients


@functools.cache
def _primes(count: int) -> tuple[int, ...]:
    """The `count` largest primes below 2^31 (products of two residues fit in an int64)."""
    divisors = np.arange(3, math.isqrt(2**31) + 1, 2)
    primes: list[int] = []
    candidate = 2**31 - 1
    while len(primes) < count:
        if np.all(candidate % divisors != 0):
            primes.append(candidate)
        candidate -= 2
    return tuple(primes)


def _determinants_modulo(batch: np.ndarray, moduli: np.ndarray) -> np.ndarray:
    """det(batch[b]) mod moduli[b] for a stack of square matrices with entries in
    [0, moduli[b]), by Gaussian elimination with a pivot per matrix."""
    batch = batch.copy()
    count, size = batch.shape[:2]
    rows = np.arange(count)
    determinants = np.ones(count, dtype=np.int64)
    for k in range(size):
        pivot_rows = k + np.argmax(batch[:, k:, k] != 0, axis=1)
        swapped = pivot_rows != k
        top = batch[rows, k].copy()
        batch[rows, k] = batch[rows, pivot_rows]
        batch[rows, pivot_rows] = top
        pivots = batch[rows, k, k]
        determinants = np.where(swapped, moduli - determinants, determinants) * pivots % moduli
        inverses = np.array(
            [pow(int(p), -1, int(m)) if p else 0 for p, m in zip(pivots, moduli, strict=True)],
            dtype=np.int64,
        )
        factors = batch[:, k + 1 :, k] * inverses[:, None] % moduli[:, None]
        below = batch[:, k + 1 :, k:] - factors[:, :, None] * batch[:, None, k, k:]
        batch[:, k + 1 :, k:] = below % moduli[:, None, None]
    return determinants % moduli


def _interpolate_modulo(points: list[int], values: list[int], prime: int) -> list[int]:
    """Coefficients, from t^0 up, of the polynomial of degree < len(points) through (points,
    values) modulo `prime`, by Newton's divided differences (points consecutive integers)."""
    differences = list(values)
    for gap in range(1, len(points)):
        inverse = pow(gap, -1, prime)
        for index in range(len(points) - 1, gap - 1, -1):
            differences[index] = (differences[index] - differences[index - 1]) * inverse % prime
    coefficients = [0] * len(points)
    for index in range(len(points) - 1, -1, -1):  # Horner: c = c * (t - point) + difference
        shifted = [0, *coefficients[:-1]]
        coefficients = [
            (high - points[index] * low) % prime
            for high, low in zip(shifted, coefficients, strict=True)
        ]
        coefficients[0] = (coefficients[0] + differences[index]) % prime
    return coefficients


def _normalised(coefficients: list[int]) -> tuple[int, ...]:
    """Without the factor t^k (zero coefficients at either end), lowest coefficient positive."""
    nonzero = [index for index, value in enumerate(coefficients) if value != 0]
    if not nonzero:
        return (0,)
    kept = coefficients[nonzero[0] : nonzero[-1] + 1]
    return tuple(kept if kept[0] > 0 else [-value for value in kept])
