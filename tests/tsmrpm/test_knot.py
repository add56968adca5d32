"""The knot check: known knots, ropes with tails, invariance, and an independent oracle.

The oracle reads a PD code that this file builds on its own, by brute force along a random
projection, and identifies the knot with spherogram's knot Floer homology (whose graded Euler
characteristic is the Alexander polynomial, and which detects the unknot and the genus-one
fibred knots, the trefoils and the figure-eight); it shares neither code nor projection with
`knot_type`. (SnapPy's census would confirm the figure-eight too, but its module is named
`snappy`, as the compression library Dask's `distributed` imports, and breaks Dask.)

`python tests/tsmrpm/test_knot.py` measures the cost of a call on ropes of 40 and 80 nodes.
"""

import collections
import sys
import timeit

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tsmrpm import knot_type, resample_curve
from tsmrpm.knot import (
    _FRAMES,
    _alexander_matrix,
    _alexander_polynomial,
    _determinant_polynomial,
    _diagram,
    _normalised,
    _normalised_polygon,
)

ANGLES = np.linspace(0.0, 2.0 * np.pi, 240, endpoint=False)


def torus_knot(p, q, angles=ANGLES):
    """The (p, q) torus knot on the torus of radii 2 and 1 about the z axis."""
    radius = 2.0 + np.cos(q * angles)
    return np.column_stack(
        [radius * np.cos(p * angles), radius * np.sin(p * angles), -np.sin(q * angles)]
    )


def trefoil(angles=ANGLES, mirror=False):
    """The standard trefoil (x, y, z) = (sin t + 2 sin 2t, cos t - 2 cos 2t, -sin 3t)."""
    z = -np.sin(3 * angles)
    return np.column_stack(
        [
            np.sin(angles) + 2 * np.sin(2 * angles),
            np.cos(angles) - 2 * np.cos(2 * angles),
            -z if mirror else z,
        ]
    )


def figure_eight(angles=ANGLES):
    """(x, y, z) = ((2 + cos 2t) cos 3t, (2 + cos 2t) sin 3t, sin 4t)."""
    radius = 2.0 + np.cos(2 * angles)
    return np.column_stack(
        [radius * np.cos(3 * angles), radius * np.sin(3 * angles), np.sin(4 * angles)]
    )


def circle(angles=ANGLES):
    return np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])


def torus_polynomial(p, q):
    """(t^pq - 1)(t - 1) / ((t^p - 1)(t^q - 1)), the torus knot's Alexander polynomial."""
    numerator = np.polymul(np.r_[1, np.zeros(p * q - 1), -1], [1, -1])
    denominator = np.polymul(np.r_[1, np.zeros(p - 1), -1], np.r_[1, np.zeros(q - 1), -1])
    quotient, remainder = np.polydiv(numerator, denominator)
    assert not np.any(np.abs(remainder) > 1e-9)
    return tuple(int(round(c)) for c in quotient)


def polynomial(points, closed=True):
    return _alexander_polynomial(_normalised_polygon(np.asarray(points, dtype=float), closed))


KNOWN = {
    "circle": (circle(), "unknot"),
    "trefoil": (trefoil(), "trefoil"),
    "mirror trefoil": (trefoil(mirror=True), "trefoil"),
    "figure-eight": (figure_eight(), "figure-eight"),
    "T(2,3)": (torus_knot(2, 3), "trefoil"),
    "T(3,2)": (torus_knot(3, 2), "trefoil"),
    "T(2,5)": (torus_knot(2, 5), "other"),
    "T(3,4)": (torus_knot(3, 4), "other"),
    "T(2,7)": (torus_knot(2, 7), "other"),
    "T(3,5)": (torus_knot(3, 5), "other"),
}


@pytest.mark.parametrize("name", list(KNOWN))
def test_known_closed_curves_are_named(name):
    points, expected = KNOWN[name]
    assert knot_type(points, closed=True) == expected


@pytest.mark.parametrize(("p", "q"), [(2, 3), (2, 5), (2, 7), (3, 4), (3, 5)])
def test_torus_knots_have_their_alexander_polynomial(p, q):
    assert polynomial(torus_knot(p, q)) == torus_polynomial(p, q)


def test_the_figure_eight_and_the_cinquefoil_share_a_determinant_but_not_a_name():
    def determinant(coefficients):  # |Delta(-1)|
        return abs(sum(c * (-1) ** k for k, c in enumerate(coefficients)))

    assert determinant(polynomial(figure_eight())) == determinant(polynomial(torus_knot(2, 5)))
    assert knot_type(figure_eight(), closed=True) != knot_type(torus_knot(2, 5), closed=True)


def random_rotation(rng, proper=True):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if (np.linalg.det(q) < 0) == proper:
        q[:, 0] = -q[:, 0]
    return q


def moved(points, rng, scale_exponent=0.0, mirror=False):
    """`points` rotated (reflected with `mirror`), scaled by 10^scale_exponent and shifted."""
    scale = 10.0**scale_exponent
    shift = rng.uniform(-1.0, 1.0, 3) * 10.0 ** rng.uniform(-3, 6) * scale
    return scale * points @ random_rotation(rng, proper=not mirror).T + shift


@settings(max_examples=30, deadline=None)
@given(
    name=st.sampled_from(list(KNOWN)),
    seed=st.integers(0, 2**32 - 1),
    scale_exponent=st.floats(-6.0, 6.0),
    mirror=st.booleans(),
    start=st.integers(0, len(ANGLES) - 1),
    reverse=st.booleans(),
)
def test_the_name_ignores_motion_units_mirrors_and_where_the_curve_starts(
    name, seed, scale_exponent, mirror, start, reverse
):
    points, expected = KNOWN[name]
    points = np.roll(points, -start, axis=0)[:: -1 if reverse else 1]
    copy = moved(points, np.random.default_rng(seed), scale_exponent, mirror)
    assert knot_type(copy, closed=True) == expected


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(list(KNOWN)), seed=st.integers(0, 2**32 - 1))
def test_a_perturbed_copy_ties_the_same_knot(name, seed):
    rng = np.random.default_rng(seed)
    points, expected = KNOWN[name]
    # 0.02 of a curve of radius 3: far below the distance between its strands.
    noisy = points + rng.normal(0.0, 0.02, points.shape)
    assert knot_type(moved(noisy, rng), closed=True) == expected


def with_tails(closed_curve, tail=10.0, spread=0.0, tail_points=30):
    """An open rope: `closed_curve` cut at its point farthest from the z axis, its two ends
    going on straight and outward for `tail` (spread apart by `spread` radians each way)."""
    radial = np.linalg.norm(closed_curve[:, :2], axis=1)
    cut = int(np.argmax(radial))
    knot = np.roll(closed_curve, -cut - 1, axis=0)[:-1]  # without the cut vertex
    outward = np.r_[closed_curve[cut, :2] / radial[cut], 0.0]
    across = np.array([-outward[1], outward[0], 0.0])
    steps = np.linspace(0.0, tail, tail_points + 1)[1:, None]
    root_side = outward * np.cos(spread) + across * np.sin(spread)
    free_side = outward * np.cos(spread) - across * np.sin(spread)
    return np.vstack([knot[0] + steps[::-1] * root_side, knot, knot[-1] + steps * free_side])


def helix(turns=5, points=200):
    """A coil along the z axis with straight ends: many crossings, no knot."""
    angles = np.linspace(0.0, 2 * np.pi * turns, points)
    coil = np.column_stack([np.cos(angles), np.sin(angles), 0.2 * angles])
    return np.vstack([coil[0] - [0, 0, 5], coil, coil[-1] + [0, 0, 5]])


OPEN_ROPES = {
    "trefoil with tails": (with_tails(trefoil()), "trefoil"),
    "mirror trefoil with spread tails": (with_tails(trefoil(mirror=True), spread=0.6), "trefoil"),
    "figure-eight with tails": (with_tails(figure_eight(), spread=0.3), "figure-eight"),
    "cinquefoil with tails": (with_tails(torus_knot(2, 5)), "other"),
    "cut circle with tails": (with_tails(circle(), spread=1.0), "unknot"),
    "coil": (helix(), "unknot"),
    "straight rope": (
        np.column_stack([np.linspace(0, 1, 40), np.zeros(40), np.zeros(40)]),
        "unknot",
    ),
}


@pytest.mark.parametrize("name", list(OPEN_ROPES))
def test_open_ropes_are_closed_far_outside_their_knot(name):
    rope, expected = OPEN_ROPES[name]
    assert knot_type(rope) == expected
    rng = np.random.default_rng(7)
    assert knot_type(moved(rope, rng)) == expected
    assert knot_type(moved(rope[::-1], rng, scale_exponent=-2.0, mirror=True)) == expected


@pytest.mark.parametrize("nodes", [40, 80])
def test_a_knotted_rope_of_a_simulations_resolution_is_named(nodes):
    for name, expected in [("trefoil with tails", "trefoil"), ("coil", "unknot")]:
        rope = resample_curve(OPEN_ROPES[name][0], nodes)
        assert knot_type(rope) == expected


def first_crossing(image):
    """The first pair of segments of a closed polygon's image that cross, and where along the
    first they cross."""
    count = len(image)
    for first in range(count):
        direction = image[(first + 1) % count] - image[first]
        for second in range(first + 2, count - (first == 0)):
            other = image[(second + 1) % count] - image[second]
            offset = image[second] - image[first]
            denominator = direction[0] * other[1] - direction[1] * other[0]
            along = (offset[0] * other[1] - offset[1] * other[0]) / denominator
            across = (offset[0] * direction[1] - offset[1] * direction[0]) / denominator
            if 0 < along < 1 and 0 < across < 1:
                return first, second, along
    raise AssertionError("no crossing")


def test_a_degenerate_projection_gives_way_to_the_next():
    # Slide a vertex of the trefoil, in the first projection's image plane, onto the image of
    # the segment it crosses: that projection is degenerate, and the next one names the knot.
    frame = _FRAMES[0]
    curve = _normalised_polygon(trefoil(), closed=True)
    image = curve @ frame[:2].T
    first, second, along = first_crossing(image)
    meeting = image[first] + along * (image[(first + 1) % len(image)] - image[first])
    curve[second] = meeting @ frame[:2] + (curve[second] @ frame[2]) * frame[2]

    assert _diagram(curve, _FRAMES[0]) is None
    assert _diagram(curve, _FRAMES[1]) is not None
    assert knot_type(curve, closed=True) == "trefoil"


BOW_TIE = [[0, 0, 0], [1, 1, 0], [1, -1, 0], [0, 0, 0.0], [-1, 1, 0], [-1, -1, 0]]


@pytest.mark.parametrize(
    "points",
    [BOW_TIE, trefoil() * [1, 1, 0], trefoil(np.linspace(0, 6, 101)) * [1, 1, 0]],
    ids=["through a vertex", "flat trefoil", "flat trefoil, crossings off the vertices"],
)
def test_a_curve_through_itself_is_refused(points):
    with pytest.raises(ValueError, match="`points` to be a curve that does not pass through"):
        knot_type(points, closed=True)


def test_an_open_rope_through_its_closure_is_refused():
    # The trefoil cut open at t = 0, (0, -1, 0): the ray from its centre through that end
    # meets the curve at t = pi, (0, -3, 0).
    with pytest.raises(ValueError, match="`points` to be a rope whose closure does not pass"):
        knot_type(trefoil(np.linspace(0.0, 2.0 * np.pi, 120, endpoint=False)))


def test_a_repeated_first_point_closing_the_curve_changes_nothing():
    points = trefoil()
    assert knot_type(np.vstack([points, points[:1]]), closed=True) == "trefoil"


@pytest.mark.parametrize("closed", [False, True])
def test_coinciding_consecutive_points_and_a_single_place_are_refused(closed):
    with pytest.raises(ValueError, match="`points` to have no two consecutive points that"):
        knot_type(np.repeat(trefoil(), 2, axis=0), closed=closed)
    with pytest.raises(ValueError, match="points 3 and 4 within 1e-06 of the curve's radius"):
        knot_type(np.insert(trefoil(), 4, trefoil()[3] + 1e-9, axis=0), closed=closed)
    with pytest.raises(ValueError, match="`points` to be a curve, got every point at one"):
        knot_type(np.zeros((10, 3)), closed=closed)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"points": np.zeros((5, 2))}, r"`points` to have shape \(N, 3\), got \(5, 2\)"),
        ({"points": np.zeros((3, 3))}, "`points` to have at least 4 points, got 3"),
        ({"points": np.full((5, 3), np.nan)}, "`points` to contain only finite values"),
        ({"points": np.zeros((5, 3)), "closed": "yes"}, "`closed` to be True or False"),
    ],
)
def test_bad_input_is_refused_by_name(arguments, message):
    with pytest.raises(ValueError, match=message):
        knot_type(**arguments)


def exact_determinant(matrix):
    """Bareiss's fraction-free elimination in Python integers."""
    rows, sign, previous = [[int(x) for x in row] for row in matrix], 1, 1
    size = len(rows)
    for k in range(size - 1):
        if rows[k][k] == 0:
            swap = next((r for r in range(k + 1, size) if rows[r][k]), None)
            if swap is None:
                return 0
            rows[k], rows[swap], sign = rows[swap], rows[k], -sign
        for i in range(k + 1, size):
            for j in range(k + 1, size):
                rows[i][j] = (rows[i][j] * rows[k][k] - rows[i][k] * rows[k][j]) // previous
        previous = rows[k][k]
    return sign * rows[-1][-1]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(1, 9), entries=st.sampled_from([1, 40]))
def test_the_determinant_polynomial_is_exact(seed, size, entries):
    # Entries up to 40 give coefficients up to ~1e20: several primes and the remainder theorem.
    rng = np.random.default_rng(seed)
    constant, linear = rng.integers(-entries, entries + 1, (2, size, size))
    coefficients = _determinant_polynomial(constant, linear)
    assert len(coefficients) == size + 1
    for t in range(-3, 4):
        value = sum(c * t**k for k, c in enumerate(coefficients))
        assert value == exact_determinant(constant + t * linear)


# The oracle.


def pd_code(polygon, rotation):
    """The PD code of the closed polygon seen down the rotated z axis: one [a, b, c, d] per
    crossing, the edges around it counterclockwise from the incoming under edge, edges
    numbered 1, 2, ... along the curve between consecutive crossings."""
    points = polygon @ rotation.T
    count = len(points)
    passes = []  # (segment, fraction along it, crossing, under?, direction)
    for i in range(count):
        start, end = points[i], points[(i + 1) % count]
        for j in range(i + 2, count - (i == 0)):
            other_start, other_end = points[j], points[(j + 1) % count]
            r, s = end[:2] - start[:2], other_end[:2] - other_start[:2]
            w = other_start[:2] - start[:2]
            denominator = r[0] * s[1] - r[1] * s[0]
            if denominator == 0:
                continue
            a = (w[0] * s[1] - w[1] * s[0]) / denominator
            b = (w[0] * r[1] - w[1] * r[0]) / denominator
            if 0 < a < 1 and 0 < b < 1:
                height_i = start[2] + a * (end[2] - start[2])
                height_j = other_start[2] + b * (other_end[2] - other_start[2])
                crossing = len(passes) // 2
                passes.append((i, a, crossing, height_i < height_j, r))
                passes.append((j, b, crossing, height_j < height_i, s))
    passes.sort(key=lambda item: (item[0], item[1]))
    edges = len(passes)
    under, over = {}, {}
    for index, (_, _, crossing, is_under, direction) in enumerate(passes):
        entry = (index + 1, (index + 1) % edges + 1, direction)  # edge in, edge out
        (under if is_under else over)[crossing] = entry
    code = []
    for crossing in sorted(under):
        under_in, under_out, under_direction = under[crossing]
        over_in, over_out, over_direction = over[crossing]
        if under_direction[0] * over_direction[1] - under_direction[1] * over_direction[0] > 0:
            code.append([under_in, over_in, under_out, over_out])
        else:
            code.append([under_in, over_out, under_out, over_in])
    return code


def oracle(polygon, rotation):
    """The knot and its Alexander polynomial (normalised as the library's), from
    spherogram."""
    import spherogram  # the test extra's knot oracle

    code = pd_code(polygon, rotation)
    link = spherogram.Link(code) if code else None
    if link is not None:
        link.simplify("global")
    if link is None or not link.crossings:
        return "unknot", (1,)
    floer = link.knot_floer_homology()
    euler = collections.Counter()
    for (alexander, maslov), rank in floer["ranks"].items():
        euler[alexander] += rank if maslov % 2 == 0 else -rank
    terms = [euler[k] for k in range(min(euler), max(euler) + 1)]
    while terms[-1] == 0:
        terms.pop()
    while terms[0] == 0:
        terms.pop(0)
    terms = terms if terms[0] > 0 else [-c for c in terms]
    if floer["total_rank"] == 1:
        name = "unknot"  # knot Floer homology detects the unknot (Ozsvath and Szabo, 2004)
    elif floer["seifert_genus"] == 1 and floer["fibered"]:  # a trefoil or the figure-eight
        name = "trefoil" if floer["tau"] != 0 else "figure-eight"
    else:
        name = "other"
    return name, tuple(terms)


def random_polygon(rng):
    """A closed polygon: 10 to 20 points uniform in a ball, or a closed walk of 20 to 30 unit
    steps."""
    if rng.random() < 0.5:
        count = int(rng.integers(10, 21))
        directions = rng.normal(size=(count, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return directions * rng.random((count, 1)) ** (1 / 3)
    steps = rng.normal(size=(int(rng.integers(20, 31)), 3))
    steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    return np.cumsum(steps - steps.mean(axis=0), axis=0)


def test_random_polygons_agree_with_an_independent_oracle():
    names, disagreements = collections.Counter(), []
    for seed in range(200):
        rng = np.random.default_rng([2024, seed])
        polygon = random_polygon(rng)
        name, terms = oracle(polygon, random_rotation(rng))
        mine = polynomial(polygon)
        assert sum(mine) in (1, -1)  # Delta(1) = +-1 for every knot
        if (knot_type(polygon, closed=True), mine) != (name, terms):
            disagreements.append((seed, knot_type(polygon, closed=True), mine, name, terms))
        names[name] += 1
    assert disagreements == []
    assert names["trefoil"] >= 10 and names["figure-eight"] >= 3 and names["other"] >= 5


def random_rope(rng):
    """An open rope of 40 to 80 unit segments whose heading drifts at random."""
    heading, steps = rng.normal(size=3), []
    for _ in range(int(rng.integers(40, 81)) - 1):
        heading = heading / np.linalg.norm(heading) + 1.5 * rng.normal(size=3)
        steps.append(heading / np.linalg.norm(heading))
    return np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])


def test_random_open_ropes_agree_with_the_oracle_on_their_closure():
    # The closure is the library's (it defines the knot of an open rope); the crossings, the
    # polynomial and the name are not.
    names = collections.Counter()
    for seed in range(50):
        rng = np.random.default_rng([7, seed])
        rope = random_rope(rng)
        closure = _normalised_polygon(rope, closed=False)
        name, terms = oracle(closure, random_rotation(rng))
        assert (knot_type(rope), polynomial(rope, closed=False)) == (name, terms), seed
        names[name] += 1
    assert names["unknot"] < 50


def test_every_generic_projection_gives_the_same_polynomial():
    for seed in range(20):
        polygon = random_polygon(np.random.default_rng([2024, seed]))
        curve = _normalised_polygon(polygon, closed=True)
        found = set()
        for frame in _FRAMES:
            diagram = _diagram(curve, frame)
            if diagram is not None:
                found.add(_normalised(_determinant_polynomial(*_alexander_matrix(*diagram))))
        assert found == {polynomial(polygon)}


def measure(repeats=200):
    """The cost of a call on a trefoil with tails resampled to 40 and 80 nodes (best of 7), and
    on the random ropes of the oracle's test (median and worst)."""
    for nodes in (40, 80):
        rope = resample_curve(with_tails(trefoil()), nodes)
        best = min(timeit.repeat(lambda rope=rope: knot_type(rope), number=repeats, repeat=7))
        crossings = len(_diagram(_normalised_polygon(rope, False), _FRAMES[0])[0])
        print(f"{nodes} nodes, {crossings} crossings: {best / repeats * 1e3:.2f} ms a call")
    costs, crossings = [], []
    for seed in range(50):
        rope = random_rope(np.random.default_rng([7, seed]))
        costs.append(min(timeit.repeat(lambda rope=rope: knot_type(rope), number=5, repeat=3)) / 5)
        crossings.append(len(_diagram(_normalised_polygon(rope, False), _FRAMES[0])[0]))
    print(
        f"random ropes of 40 to 80 nodes, {np.median(crossings):.0f} crossings (median, at most "
        f"{max(crossings)}): {np.median(costs) * 1e3:.2f} ms a call (median), "
        f"{max(costs) * 1e3:.1f} ms at worst"
    )


if __name__ == "__main__":
    measure(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
