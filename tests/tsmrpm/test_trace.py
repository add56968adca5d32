"""Tracing a rope in an unordered cloud of its surface, and the polyline distance.

`python tests/tsmrpm/test_trace.py [COUNT]` measures the tracer on COUNT random ropes of each
family (the figures of docs/library.md).
"""

import sys
import time

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from ropes import l_rope, random_curve

from tsmrpm import polyline_distance, resample_curve, trace_rope

LENGTH = 0.4  # the benchmark's rope, m
RADIUS = 0.005  # its radius, m
NODES = 21


def arc_of(curve):
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])


def along(curve, arc):
    return np.column_stack([np.interp(arc, arc_of(curve), axis) for axis in curve.T])


def smooth_rope(rng):
    """A 40 cm planar rope whose curvature is a random sum of three sines (up to ~15 1/m)."""
    arc = np.linspace(0.0, LENGTH, 401)
    curvature = sum(
        rng.uniform(-6, 6) * np.sin(2 * np.pi * k * arc / LENGTH + rng.uniform(0, 2 * np.pi))
        for k in range(1, 4)
    )
    heading = rng.uniform(-np.pi, np.pi) + np.concatenate(
        [[0.0], np.cumsum(curvature[:-1] * np.diff(arc))]
    )
    steps = np.column_stack([np.cos(heading[:-1]), np.sin(heading[:-1])]) * np.diff(arc)[:, None]
    return rng.uniform(-0.1, 0.1, 2) + np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


def random_l(rng, corner_deg=None):
    """An L of the benchmark's grid kind, at a random place and heading, finely sampled."""
    return l_rope(
        first_side=rng.uniform(0.1, 0.3),
        corner_deg=rng.uniform(45.0, 135.0) if corner_deg is None else corner_deg,
        heading_deg=rng.uniform(-180.0, 180.0),
        root=rng.uniform(-0.1, 0.1, 2),
        nodes=401,
    )


def half_tube_cloud(rng, centreline, points, depth_noise=0.001, hidden=0.03):
    """What a camera above sees of a tube of RADIUS lying on the table along the planar
    `centreline`: points uniform over the tube's outline, on its upper half, with Gaussian
    depth noise, and a stretch of `hidden` arc length (a gripper) left out; (M, 3)."""
    arc = rng.uniform(0.0, LENGTH, points)
    if hidden:
        start = rng.uniform(0.02, LENGTH - hidden - 0.02)
        arc = arc[(arc < start) | (arc > start + hidden)]
    tangent = np.gradient(centreline, axis=0)
    tangent = along(tangent, arc * arc_of(centreline)[-1] / LENGTH)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    across = rng.uniform(-RADIUS, RADIUS, len(arc))
    plan = along(centreline, arc) + across[:, None] * np.column_stack(
        [-tangent[:, 1], tangent[:, 0]]
    )
    height = RADIUS + np.sqrt(RADIUS**2 - across**2) + rng.normal(0.0, depth_noise, len(arc))
    return np.column_stack([plan, height])


def true_nodes(centreline, dim):
    """The rope's nodes: on the tube's axis, at height RADIUS in 3D."""
    nodes = along(centreline, np.linspace(0.0, LENGTH, NODES))
    return nodes if dim == 2 else np.column_stack([nodes, np.full(NODES, RADIUS)])


def max_turn(curve):
    """The largest angle between consecutive segments, rad."""
    steps = np.diff(curve, axis=0)
    steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    return float(np.max(np.arccos(np.clip(np.sum(steps[1:] * steps[:-1], axis=1), -1.0, 1.0))))


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def goal_case(rng, family, dim):
    """A rope of `family` and its half-tube cloud (300 to 800 points, 1 mm depth noise, 3 cm
    hidden), in 3D or projected onto the table."""
    centreline = (
        smooth_rope(rng) if family == "smooth" else random_l(rng, 45.0 if family == "L45" else None)
    )
    cloud = half_tube_cloud(rng, centreline, int(rng.integers(300, 801)))
    return true_nodes(centreline, dim), cloud[:, :dim]


# Property tests on thin noisy curves: random smooth 2D and 3D curves, 1 mm noise, 3 cm hidden.
@settings(max_examples=25, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), dim=st.sampled_from([2, 3]))
def test_random_smooth_curves_are_traced_node_by_node(seed, dim):
    rng = np.random.default_rng(seed)
    curve = random_curve(rng, NODES, dim=dim, turn=0.3)
    truth = resample_curve(curve * LENGTH / arc_of(curve)[-1], NODES)
    # Smooth: at most 0.4 rad between 2 cm segments. Sharper 3D bends can be taken for
    # corners, and a hidden stretch on one can be bridged off the rope, slipping by centimetres
    # (on 300 random 3D curves, 5% of those turning up to 0.8 rad did).
    assume(max_turn(truth) < 0.4)
    arc = rng.uniform(0.0, LENGTH, 500)
    start = rng.uniform(0.02, LENGTH - 0.05)
    arc = arc[(arc < start) | (arc > start + 0.03)]
    cloud = along(truth, arc) + rng.normal(0.0, 0.001, (len(arc), dim))

    traced = trace_rope(cloud, truth[0], LENGTH)

    assert traced.shape == (NODES, dim)
    np.testing.assert_array_equal(traced[0], truth[0])
    # Nodes are equal arc lengths apart on a traced curve of the rope's length, so the chords
    # between them are at most that long; they fall short by 1 - theta^2 / 24 at a turn of
    # theta between nodes (0.4% at 0.3 rad), and a walk that wandered would fall far shorter.
    assert 0.98 * LENGTH < arc_of(traced)[-1] <= LENGTH * (1 + 1e-12)
    # 1 mm noise and the 3 cm bridged straight measure 1 to 3 mm RMS (worst 4.7 mm on 175
    # such 3D curves); 1.5 cm per node is a slip of under a node spacing, far below a trace
    # that lost the rope.
    assert rms(traced, truth) < 0.006
    assert np.max(np.linalg.norm(traced - truth, axis=1)) < 0.015


@pytest.mark.parametrize("dim", [2, 3])
def test_half_tube_clouds_with_a_hidden_stretch_give_the_centreline(dim):
    """The goal case: smooth ropes seen from above, 1 mm depth noise, 3 cm hidden."""
    errors = []
    for case in range(20):
        truth, cloud = goal_case(np.random.default_rng([1, case]), "smooth", dim)
        traced = trace_rope(cloud, truth[0], LENGTH)
        errors.append(rms(traced, truth))
        # As above; the walk also jitters across the tube's width (about 1% of its length).
        assert 0.97 * LENGTH < arc_of(traced)[-1] <= LENGTH * (1 + 1e-12)
    # Measured over 100 ropes: median 2.5 mm in 2D; in 3D 5.4 mm, of which 3.9 mm is the
    # height of the seen surface's centroid above the axis (pi r / 4). A trace that zigzags
    # across the width comes out longer, so its nodes lag by centimetres.
    median_bound, worst_bound = (0.004, 0.008) if dim == 2 else (0.0065, 0.011)
    assert np.median(errors) < median_bound
    assert max(errors) < worst_bound


def test_the_45_degree_l_is_followed_round_its_corner():
    """The two sides of a 45-degree L touch near the corner: the trace must go round it
    rather than jump across, so the node at the corner stays at the corner."""
    for case in range(20):
        rng = np.random.default_rng([2, case])
        first_side = rng.choice([0.1, 0.14, 0.18, 0.22, 0.26, 0.3])  # a node at the corner
        centreline = l_rope(first_side=first_side, corner_deg=45.0, nodes=401)
        centreline = centreline @ np.linalg.qr(rng.normal(size=(2, 2)))[0]
        truth = true_nodes(centreline, 2)
        cloud = half_tube_cloud(rng, centreline, 600)[:, :2]

        traced = trace_rope(cloud, truth[0], LENGTH)

        corner = int(round(first_side / 0.02))
        # A jump across skips the corner by 2 to 4 cm; measured corner errors are under 1.2 cm
        # (the tip is where the trace turns, about a half-width short of the surface).
        assert np.linalg.norm(traced[corner] - truth[corner]) < 0.02
        # Mean distance of the polylines: about 1 mm measured; 4 mm is well below the 1 to
        # 2 cm of a trace that cuts across.
        assert polyline_distance(traced, truth) < 0.004


def test_a_hidden_free_end_is_continued_straight():
    """A straight rope whose last 10 cm is hidden: the rest goes on along the last heading."""
    truth = np.column_stack([np.linspace(0.0, LENGTH, NODES), np.zeros(NODES)])
    rng = np.random.default_rng(3)
    arc = rng.uniform(0.0, 0.3, 300)
    cloud = along(truth, arc) + rng.normal(0.0, 0.001, (300, 2))

    traced = trace_rope(cloud, truth[0], LENGTH)

    # 1 mm noise tilts the last heading by a few mrad: 1 cm at 40 cm would be 25 mrad.
    np.testing.assert_allclose(traced, truth, atol=0.01)


def test_the_order_of_the_cloud_does_not_matter():
    truth, cloud = goal_case(np.random.default_rng(4), "L", 2)
    shuffled = cloud[np.random.default_rng(5).permutation(len(cloud))]
    np.testing.assert_allclose(
        trace_rope(shuffled, truth[0], LENGTH), trace_rope(cloud, truth[0], LENGTH), atol=1e-12
    )


def test_units_do_not_matter():
    """In millimetres and shifted far away, the same trace (the walk's scales follow `length`)."""
    truth, cloud = goal_case(np.random.default_rng(6), "smooth", 3)
    metres = trace_rope(cloud, truth[0], LENGTH)
    offset = np.array([1e4, -2e4, 3e3])
    millimetres = trace_rope(1e3 * cloud + offset, 1e3 * truth[0] + offset, 1e3 * LENGTH)
    np.testing.assert_allclose((millimetres - offset) / 1e3, metres, atol=1e-9)


def test_nodes_sets_the_resolution():
    truth, cloud = goal_case(np.random.default_rng(7), "smooth", 2)
    fine = trace_rope(cloud, truth[0], LENGTH, nodes=81)
    coarse = trace_rope(cloud, truth[0], LENGTH, nodes=21)
    # The same walk resampled: every fourth node of 81 is a node of 21.
    np.testing.assert_allclose(fine[::4], coarse, atol=1e-12)
    assert trace_rope(cloud, truth[0], LENGTH, nodes=2).shape == (2, 2)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"cloud": np.empty((0, 2))}, "`cloud`.*at least 1 points"),
        ({"cloud": [[0.0, np.nan], [0.1, 0.0]]}, "`cloud`.*finite"),
        ({"cloud": np.zeros((5, 4))}, "`cloud`.*shape"),
        ({"cloud": np.zeros(5)}, "`cloud`.*shape"),
        ({"root": [0.0, 0.0, 0.0]}, "`root`.*shape \\(2\\)"),
        ({"root": [np.inf, 0.0]}, "`root`.*finite"),
        ({"length": 0.0}, "`length`.*> 0"),
        ({"length": -0.4}, "`length`.*> 0"),
        ({"length": np.nan}, "`length`"),
        ({"nodes": 1}, "`nodes`.*integer in \\[2, "),
        ({"nodes": 2.5}, "`nodes`"),
        ({"max_gap": 0.0}, "`max_gap`.*> 0"),
        ({"cloud": [[0.0, 0.0]]}, "`cloud` to have at least 2 points at distinct places.*got 1"),
        ({"cloud": np.full((30, 2), 0.01)}, "`cloud` to have at least 2 points.*got 1"),
        ({"root": [-0.1, 0.0]}, "`root` within `max_gap` = 0.05"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(change, match):
    arguments = {
        "cloud": np.column_stack([np.linspace(0.0, 0.4, 50), np.zeros(50)]),
        "root": [0.0, 0.0],
        "length": 0.4,
        "nodes": 21,
    } | change
    with pytest.raises(ValueError, match=match):
        trace_rope(**arguments)


def test_polyline_distance():
    line = np.column_stack([np.linspace(0.0, 1.0, 11), np.zeros(11)])
    assert polyline_distance(line, line) == 0.0
    # Vertices are compared with the other polyline, not its vertices: a resampled copy is 0.
    assert polyline_distance(line, line[::5]) == pytest.approx(0.0, abs=1e-15)
    assert polyline_distance(line, line + [0.0, 0.2]) == pytest.approx(0.2)
    tent = np.array([[0.0, 0.0], [0.5, 0.3], [1.0, 0.0]])
    assert polyline_distance(line, tent) > 0.0
    assert polyline_distance(tent, line) == polyline_distance(line, tent)
    turn = np.linalg.qr(np.random.default_rng(8).normal(size=(3, 3)))[0]
    line3, tent3 = (np.column_stack([c, np.zeros(len(c))]) @ turn.T + 5.0 for c in (line, tent))
    assert polyline_distance(line3, tent3) == pytest.approx(polyline_distance(line, tent))
    with pytest.raises(ValueError, match="`b`.*shape"):
        polyline_distance(line, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="`a`.*at least 2 points"):
        polyline_distance(line[:1], line)


def measure(count):
    """Print the figures of docs/library.md: the RMS node error, the polyline distance and the
    time per call over `count` ropes of each family."""
    for family in ("smooth", "L", "L45"):
        for dim in (3, 2):
            errors, distances, times = [], [], []
            for case in range(count):
                truth, cloud = goal_case(np.random.default_rng([0, case]), family, dim)
                started = time.perf_counter()
                traced = trace_rope(cloud, truth[0], LENGTH)
                times.append(time.perf_counter() - started)
                errors.append(rms(traced, truth))
                distances.append(polyline_distance(traced, truth))
            figures = [
                f"{np.median(v) * 1e3:.1f} / {np.percentile(v, 95) * 1e3:.1f} / {max(v) * 1e3:.1f}"
                for v in (errors, distances)
            ]
            print(
                f"{family:6s} {dim}D  RMS mm (median / p95 / worst) {figures[0]:18s} "
                f"polyline mm {figures[1]:18s} time {np.median(times) * 1e3:.1f} ms"
            )


if __name__ == "__main__":
    measure(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
