"""Trajectory transfer by tangent space mapping, TSM-RPM (Section IV, Eq. 10-13).

Curves are ordered polylines, root first. Segment k joins nodes k and k + 1; its unit tangent is
phi_k = (x_{k+1} - x_k) / |x_{k+1} - x_k|, a unit vector in R^n (the paper's Psi), never an angle:
tangents are mapped as unit vectors with normalised weights and renormalised, which is right
across +-180 degrees, where averaging angles is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tsmrpm._validation import as_array, as_config, as_count, as_points, as_real_array, as_scalar
from tsmrpm.cpd import CPDConfig, CPDRegistration, cpd
from tsmrpm.rotations import best_rotation, frames_along, rotation_between
from tsmrpm.rpm import Registration, RPMConfig, tps_rpm

VARIANTS = ("cartesian", "tangent")
FRAMES = ("root", "best-fit", "world")
# Below this a mapped tangent is treated as cancelled out (opposite tangents averaged).
_CANCELLED = 1e-9
# Most nodes a curve is resampled to (`rope_nodes`, resample_curve's `count`): a registration
# of N nodes sets up N x N matrices and an O(N^3) decomposition.
MAX_NODES = 10_000
# Most a test curve's segments may be, on median, times the distance from their first node to
# its nearest other node: 1 for nodes in order. The shipped configs' curves reach 1.0 (exact
# and traced ropes), 1.8 (noise.toml's 1 cm noise, a fifth of the nodes dropped); an
# unordered cloud of 21 points 6 to 15, of 200 points over 100.
MAX_SEGMENT_TO_NEAREST = 3.0
# With `rope_length`: the factor by which the test curve's length may differ from it. The
# shipped configs' curves lie within 0.85 (dropped free ends) and 1.57 (1 cm noise on 2 cm
# segments); units off by 1000, or an unordered cloud (tens of lengths), lie far outside.
ROPE_LENGTH_FACTOR = 3.0


@dataclass(frozen=True)
class TSMTransfer:
    """Result of `tsm_transfer`.

    Attributes
    ----------
    grasp_index : int
        j_G, the test node the moving gripper holds (Eq. 11): an index into `test_points`, or
        with `rope_length` into the rope's nodes (see `tsm_transfer`). Eq. (11) can pick
        the root, 0, where the training grasp node found no match (e.g. points were dropped);
        a caller whose arm cannot take that node must not send the plan.
    positions : (T, n) array
        The grasp trajectory p_{j_G}^t (Eq. 12); positions[0] is the observed test node j_G.
    shapes : (T, N', n) array
        The predicted test curve at every frame; shapes[0] is the observed test curve. With
        `rope_length`, N' is `rope_nodes` and shapes[0] the observed curve resampled as the
        rope.
    tangents : (T, N' - 1, n) array
        Unit tangents Psi^t of the test segments (Eq. 10 or 13).
    rotations : (T, n, n) array
        A gripper frame per frame, first column along the tangent at the grasp node (see
        `tsmrpm.rotations.frames_along`; a yaw about the table's normal in 2D).
    registration : Registration or CPDRegistration
        The Cartesian registration of the curves ("cartesian"; a CPDRegistration when
        registered by CPD) or of their tangent graphs ("tangent").
    alignment : (n, n) array
        The rotation applied to the training tangents before mapping (see `frame`).
    """

    grasp_index: int
    positions: np.ndarray
    shapes: np.ndarray
    tangents: np.ndarray
    rotations: np.ndarray
    registration: Registration | CPDRegistration
    alignment: np.ndarray


def tsm_transfer(
    train_frames,
    test_points,
    grasp_index: int,
    config: RPMConfig | CPDConfig | None = None,
    variant: str = "cartesian",
    frame: str = "root",
    fixed_pairs=None,
    registration: Registration | CPDRegistration | None = None,
    rope_length: float | None = None,
    rope_nodes: int | None = None,
) -> TSMTransfer:
    """Transfer a demonstration onto a test curve in tangent space (TSM-RPM).

    Parameters
    ----------
    train_frames : (T, N, n) array
        The training curve at every demonstration frame, root first, n = 2 or 3.
    test_points : (N', n) array
        The test curve, root first; N' may differ from N.
    grasp_index : int
        i_G, the training node the moving gripper holds, 0 <= i_G < N.
    config : RPMConfig or CPDConfig, optional
        Settings of the registration. Default: ``RPMConfig()`` for "cartesian", and
        ``RPMConfig(rotation_starts=1)`` for "tangent", whose graphs already share the
        arc-length axis and have their end segments anchored to each other. A
        `tsmrpm.CPDConfig` ("cartesian" only, no `fixed_pairs`) registers the curves by
        non-rigid CPD instead of TPS-RPM, and Eq. (11-13) map through CPD's posteriors; it is
        the default when `registration` is a `tsmrpm.CPDRegistration`.
    variant : {"cartesian", "tangent"}
        "cartesian" (Eq. 13, the default, which the paper found to work best): register the
        curves in Cartesian space and map training tangents with its correspondence.
        "tangent" (Eq. 10): register the tangent graphs (arc length / length, unit tangent) of
        the first frames, with the first and last segments anchored (the curves are ordered),
        and map the training tangents of every frame through f_TSM and its correspondence.
        Planar curves only (the graph of a 3D curve is 4D), N >= 5 and N' >= 3.
    frame : {"root", "best-fit", "world"}
        "cartesian" only: the frame in which training tangents are copied. "root" (default):
        turned by the rotation taking the training root segment's tangent to the test root
        segment's (in 3D the smallest such rotation), so a demonstration relative to the held
        root is replayed relative to the test root, and a rotated test curve gets a rotated
        result. "best-fit": turned by the rotation that best aligns all first-frame tangents
        under the correspondence (weighted Kabsch; rotation-equivariant in 3D too). "world":
        Eq. (13) literally, tangents copied in the world frame.
    fixed_pairs : sequence of (i, j), optional
        Known node correspondences for the Cartesian registration by TPS-RPM (e.g.
        ``[(0, 0)]``); CPD takes none.
    registration : Registration or CPDRegistration, optional
        "cartesian" only: an existing registration of ``train_frames[0]`` onto `test_points`
        (e.g. the one a TPS or CPD transfer of the same scene used) instead of computing one;
        `config` and `fixed_pairs` are then unused. With `rope_length`, it is used only where the
        test curve is kept as observed; a resampled curve is registered anew with `config` and
        `fixed_pairs` (whose test indices then are the rope's nodes).
    rope_length : float, optional
        The physical rope's length, known to the robot whatever its camera sees. Without it
        (the paper's method) the plans keep the length of the observed polyline, which noise
        lengthens. With it, the test curve is taken as a rope of `rope_nodes` nodes equally
        spaced along its length: the observed polyline is resampled at equal arc lengths to
        `rope_nodes` nodes and every segment is given the length
        ``rope_length / (rope_nodes - 1)``. A test curve that already is such a rope (N' =
        `rope_nodes` and every segment that long to 1e-12) is kept as it is, so exact
        observations give bit for bit the result without `rope_length`. Resampling, rather
        than scaling the observed segments to the length, keeps the grasp index a node of the
        real rope where points were dropped: a scaled cloud that lost the free end would take
        its last seen node, the grasped one, out to the full length.
    rope_nodes : int, optional
        With `rope_length` only: the rope's node count, >= 2 (>= 3 for "tangent"). Default N,
        the training curve's: the demonstration was made on the same rope.

    Returns
    -------
    TSMTransfer
        Without `rope_length`, `grasp_index` indexes `test_points`. With it, it indexes the
        rope's nodes: node j_G lies at arc length ``j_G * rope_length / (rope_nodes - 1)``
        from the root, whether or not the camera saw it. `shapes[0]` is then the observed
        curve as that rope, and `positions[0]` its node j_G.

    Raises
    ------
    ValueError
        For arguments of the wrong shape, type or range, and for a `test_points` that is not
        a curve's nodes in order: repeated consecutive nodes, or segments more than
        `MAX_SEGMENT_TO_NEAREST` (3) times, on median, the distance from a node to its nearest
        other node (an unordered cloud: trace it first, `tsmrpm.trace_rope`); with
        `rope_length`, also for a curve whose length differs from it by more than a factor
        `ROPE_LENGTH_FACTOR` (3; units that differ, or a cloud). The message names the
        argument.
    TypeError
        For a `config` or `registration` of the wrong class.

    Notes
    -----
    Theorem 1 with a known length (the paper's Theorem 1, Eq. 12 and 15): with `rope_length` L,
    every shape integrates unit tangents over segments of L / (rope_nodes - 1), so every
    planned shape has length L, and node j of every frame lies within its arc length
    j L / (rope_nodes - 1) <= L of the root; in particular the grasp trajectory never takes
    the grasped node farther from the root than the real rope reaches, however noisy or
    sparse the observed cloud. The root is the observed `test_points[0]`: pass the root
    gripper's position there when it is known better than the camera sees it.

    Segment weights come from node weights: training segment i (nodes i, i + 1) matches test
    segment j (nodes j, j + 1) by (M[i, j] + M[i+1, j+1]) / 2, normalised over the training
    segments for every test segment; a test segment with no weight at all takes the training
    segment at the same fraction of the arc length. The predicted shapes are integrated from
    the test root with the test curve's own segment lengths (Eq. 12), so every shape has the
    test curve's length exactly (Theorem 1), or the rope's with `rope_length`.
    """
    if config is not None and not isinstance(config, CPDConfig):
        config = as_config(config, RPMConfig)
    if registration is not None and not isinstance(registration, Registration | CPDRegistration):
        raise TypeError(
            "Expected `registration` to be an instance of Registration or CPDRegistration, got "
            f"{type(registration).__name__}."
        )
    train_frames = as_array(train_frames, "train_frames", (None, None, None))
    frames, nodes, dim = train_frames.shape
    if frames < 1 or dim not in (2, 3) or nodes < dim + 1:
        raise ValueError(
            "Expected `train_frames` to have shape (T, N, n) with T >= 1, n = 2 or 3 and "
            f"N >= n + 1, got {train_frames.shape}."
        )
    test_points = as_points(test_points, "test_points", dim=dim, min_points=2)
    rope_nodes = _check_rope(rope_length, rope_nodes, nodes, variant)
    if isinstance(grasp_index, bool) or not isinstance(grasp_index, int | np.integer):
        raise ValueError(f"Expected `grasp_index` to be an integer, got {grasp_index!r}.")
    if not 0 <= grasp_index < nodes:
        raise ValueError(f"Expected `grasp_index` in [0, {nodes}), got {grasp_index}.")
    if not isinstance(variant, str) or variant not in VARIANTS:
        raise ValueError(f"Expected `variant` in {VARIANTS}, got {variant!r}.")
    if not isinstance(frame, str) or frame not in FRAMES:
        raise ValueError(f"Expected `frame` in {FRAMES}, got {frame!r}.")
    if variant == "tangent" and dim != 2:
        raise ValueError(
            "variant='tangent' needs planar curves (n = 2): the tangent graph of a 3D curve is 4D."
        )
    if variant == "tangent" and (nodes < 5 or len(test_points) < 3):
        raise ValueError(
            "variant='tangent' needs `train_frames` with N >= 5 and `test_points` with N' >= 3 "
            f"nodes, got N = {nodes} and N' = {len(test_points)}."
        )
    config = _check_registration_kind(config, registration, variant, fixed_pairs)
    if registration is not None:
        if variant != "cartesian":
            raise ValueError("Expected `registration` only with variant='cartesian'.")
        if np.shape(registration.correspondence) != (nodes, len(test_points)):
            raise ValueError(
                f"Expected `registration` with a ({nodes}, {len(test_points)}) correspondence "
                f"(train_frames[0] onto test_points), got {np.shape(registration.correspondence)}."
            )
    train_tangents = unit_tangents(train_frames, "train_frames")  # (T, N-1, n)
    test_tangents = unit_tangents(test_points, "test_points")  # (N'-1, n)
    lengths = np.linalg.norm(np.diff(test_points, axis=0), axis=1)
    _check_ordered(test_points, lengths)
    if rope_length is not None:
        _check_length(lengths, rope_length)
    if (
        rope_nodes is not None
        and rope_length is not None
        and not _is_rope(lengths, rope_length, rope_nodes)
    ):
        test_points = resample_curve(test_points, rope_nodes)
        test_tangents = unit_tangents(test_points, "test_points")
        lengths = np.full(rope_nodes - 1, rope_length / (rope_nodes - 1))
        registration = None  # it registered the observed cloud, not this curve
    if variant == "cartesian":
        mapped, registration, test_grasp, alignment = _map_cartesian(
            train_frames,
            train_tangents,
            test_points,
            test_tangents,
            grasp_index,
            config or RPMConfig(),
            frame,
            fixed_pairs,
            registration,
        )
    else:
        mapped, registration, test_grasp = _map_tangent_graphs(
            train_frames,
            train_tangents,
            test_points,
            test_tangents,
            grasp_index,
            config or RPMConfig(rotation_starts=1),
        )
        alignment = np.eye(dim)
    mapped[0] = test_tangents  # the first frame is the observed test curve
    # Eq. (12): integrate unit tangents times the test's own segment lengths from its root.
    steps = mapped * lengths[None, :, None]
    shapes = np.concatenate(
        [
            np.broadcast_to(test_points[0], (frames, 1, dim)),
            test_points[0] + np.cumsum(steps, axis=1),
        ],
        axis=1,
    )
    grasp_tangents = mapped[:, max(test_grasp - 1, 0)]
    return TSMTransfer(
        grasp_index=test_grasp,
        positions=shapes[:, test_grasp].copy(),
        shapes=shapes,
        tangents=mapped,
        rotations=frames_along(grasp_tangents),
        registration=registration,
        alignment=alignment,
    )


def resample_curve(points: np.ndarray, count: int) -> np.ndarray:
    """`count` points at equal arc lengths along the polyline `points`, (N, n) -> (count, n).

    N >= 2, n = 2 or 3, 2 <= count <= MAX_NODES. The first and last points are kept; the
    others are interpolated linearly on the segments.
    """
    points = as_points(points, "points", min_points=2)
    count = as_count(count, "count", 2, MAX_NODES)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    targets = np.linspace(0.0, arc[-1], count)
    resampled = np.column_stack([np.interp(targets, arc, axis) for axis in points.T])
    resampled[0], resampled[-1] = points[0], points[-1]
    return resampled


def _check_registration_kind(config, registration, variant: str, fixed_pairs):
    """The registration's settings, checked against `registration`, `variant` and
    `fixed_pairs`; None keeps the variant's TPS-RPM default."""
    if config is None and isinstance(registration, CPDRegistration):
        return CPDConfig()
    if not isinstance(config, CPDConfig):
        if isinstance(registration, CPDRegistration):
            raise ValueError(
                "Expected a CPDConfig with a CPDRegistration (a resampled curve is registered "
                f"anew with `config`), got {type(config).__name__}."
            )
        return config
    if variant != "cartesian":
        raise ValueError("Expected a CPDConfig only with variant='cartesian'.")
    if fixed_pairs is not None and len(fixed_pairs) > 0:
        raise ValueError("Expected no `fixed_pairs` with a CPDConfig: CPD takes none.")
    if registration is not None and not isinstance(registration, CPDRegistration):
        raise ValueError(
            f"Expected a CPDRegistration with a CPDConfig, got {type(registration).__name__}."
        )
    return config


def _check_rope(rope_length, rope_nodes, train_nodes: int, variant: str) -> int | None:
    """Check `rope_length` and `rope_nodes`; the node count to resample to, or None."""
    if rope_length is None:
        if rope_nodes is not None:
            raise ValueError("Expected `rope_nodes` only with `rope_length`.")
        return None
    as_scalar(rope_length, "rope_length", minimum=0.0, exclusive=True)
    if rope_nodes is None:
        return train_nodes
    least = 3 if variant == "tangent" else 2
    if (
        isinstance(rope_nodes, bool)
        or not isinstance(rope_nodes, int | np.integer)
        or not least <= rope_nodes <= MAX_NODES
    ):
        raise ValueError(
            f"Expected `rope_nodes` to be an integer >= {least} for variant={variant!r} and at "
            f"most {MAX_NODES}, got {rope_nodes!r}."
        )
    return int(rope_nodes)


def _check_ordered(test_points: np.ndarray, lengths: np.ndarray) -> None:
    """Refuse a test curve whose consecutive nodes are not neighbours: its segments, on
    median, more than MAX_SEGMENT_TO_NEAREST times the distance from their first node to its
    nearest other node (a cloud in any order, not a curve)."""
    nearest = cKDTree(test_points).query(test_points[:-1], k=2)[0][:, 1]
    with np.errstate(divide="ignore"):
        ratio = float(np.median(lengths / nearest))  # repeated nodes elsewhere: inf
    if ratio > MAX_SEGMENT_TO_NEAREST:
        raise ValueError(
            "Expected `test_points` to be a curve's nodes in order, root first, got segments "
            f"{ratio:.3g} times (on median) the distance from a node to its nearest other node, "
            f"more than {MAX_SEGMENT_TO_NEAREST:g}: an unordered cloud? Trace the rope in it "
            "first (`tsmrpm.trace_rope`)."
        )


def _check_length(lengths: np.ndarray, rope_length: float) -> None:
    """Refuse a test curve whose length is more than ROPE_LENGTH_FACTOR from `rope_length`."""
    length = float(np.sum(lengths))
    if not rope_length / ROPE_LENGTH_FACTOR <= length <= ROPE_LENGTH_FACTOR * rope_length:
        raise ValueError(
            f"Expected `test_points` to be a curve within a factor {ROPE_LENGTH_FACTOR:g} of "
            f"`rope_length` = {rope_length:g} long, got {length:.3g}: are both in the same "
            "units, and the points the rope's nodes in order?"
        )


def _is_rope(lengths: np.ndarray, rope_length: float, rope_nodes: int) -> bool:
    """Whether segment `lengths` already are `rope_nodes` - 1 equal parts of `rope_length`."""
    segment = rope_length / (rope_nodes - 1)
    return len(lengths) == rope_nodes - 1 and bool(
        np.all(np.abs(lengths - segment) <= 1e-12 * segment)
    )


def unit_tangents(curves: np.ndarray, name: str = "curves") -> np.ndarray:
    """Unit tangents of the segments of root-first polylines: (..., N, n) -> (..., N - 1, n).

    `curves` : (..., N, n) array, N >= 2, real and finite; `name` is what errors call it.
    """
    curves = as_real_array(curves, name)
    if curves.ndim < 2 or curves.shape[-2] < 2 or curves.shape[-1] < 1:
        raise ValueError(
            f"Expected `{name}` to have shape (..., N, n) with N >= 2, got {curves.shape}."
        )
    steps = np.diff(curves, axis=-2)
    lengths = np.linalg.norm(steps, axis=-1, keepdims=True)
    if np.any(lengths <= 0):
        raise ValueError(f"Expected `{name}` to have no zero-length segments (repeated nodes).")
    return steps / lengths


def segment_weights(correspondence: np.ndarray) -> np.ndarray:
    """(N, N') node correspondence -> (N - 1, N' - 1) segment weights, columns summing to 1."""
    return _normalise_columns((correspondence[:-1, :-1] + correspondence[1:, 1:]) / 2)


def _combine(weights: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Psi_j = normalise(sum_i w_ij phi_i) for tangents (T, N-1, n); (T, N'-1, n).

    Where opposite tangents cancel, the segment takes the tangent of its heaviest match.
    """
    mixed = np.einsum("ij,tin->tjn", weights, tangents)
    norms = np.linalg.norm(mixed, axis=-1, keepdims=True)
    heaviest = tangents[:, np.argmax(weights, axis=0)]
    return np.where(norms > _CANCELLED, mixed / np.where(norms > 0, norms, 1.0), heaviest)


def _map_cartesian(
    train_frames,
    train_tangents,
    test_points,
    test_tangents,
    grasp_index,
    config,
    frame,
    pairs,
    registration,
):
    """Eq. (13): the Cartesian correspondence M' maps training tangents to test tangents."""
    if registration is None and isinstance(config, CPDConfig):
        registration = cpd(train_frames[0], test_points, config)
    elif registration is None:
        registration = tps_rpm(train_frames[0], test_points, config, fixed_pairs=pairs)
    correspondence = registration.correspondence
    weights = segment_weights(correspondence)
    dim = test_points.shape[1]
    if frame == "root":
        alignment = rotation_between(train_tangents[0, 0], test_tangents[0])
    elif frame == "best-fit":
        alignment = best_rotation(train_tangents[0], test_tangents, weights)
    else:
        alignment = np.eye(dim)
    mapped = _combine(weights, train_tangents @ alignment.T)
    test_grasp = int(np.argmax(correspondence[grasp_index]))  # Eq. (11)
    return mapped, registration, test_grasp, alignment


def _tangent_graph(curve: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Points (arc length of the segment's midpoint / curve length, unit tangent), (N-1, 1+n).

    Both coordinates span about 1, so the paper's metric schedule suits the graphs as it is.
    """
    lengths = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    middles = (np.cumsum(lengths) - lengths / 2) / lengths.sum()
    return np.column_stack([middles, tangents])


def _map_tangent_graphs(
    train_frames, train_tangents, test_points, test_tangents, grasp_index, config
):
    """Eq. (10): register the first tangent graphs, then psi^t = sum_i M_ij f_TSM(phi_i^t).

    Both curves are ordered, so the graphs' first and last segments are anchored to each other.
    """
    train_graph = _tangent_graph(train_frames[0], train_tangents[0])
    test_graph = _tangent_graph(test_points, test_tangents)
    ends = [(0, 0), (len(train_graph) - 1, len(test_graph) - 1)]
    registration = tps_rpm(train_graph, test_graph, config, fixed_pairs=ends)
    weights = _normalise_columns(registration.correspondence.copy())
    graphs = np.concatenate(
        [np.broadcast_to(train_graph[:, :1], train_tangents.shape[:2] + (1,)), train_tangents],
        axis=2,
    )
    warped = registration.transform(graphs.reshape(-1, graphs.shape[-1])).reshape(graphs.shape)
    mapped = _combine(weights, warped[..., 1:])
    # Eq. (11) on segments: node i_G ends training segment i_G - 1.
    segment_match = registration.correspondence[max(grasp_index - 1, 0)]
    test_grasp = 0 if grasp_index == 0 else int(np.argmax(segment_match)) + 1
    return mapped, registration, test_grasp


def _normalise_columns(weights: np.ndarray) -> np.ndarray:
    """Columns summing to 1; an empty column takes the row at the same arc-length fraction."""
    n_rows, n_columns = weights.shape
    totals = weights.sum(axis=0)
    empty = totals <= 1e-12
    if np.any(empty):
        fraction = np.arange(n_columns)[empty] / max(n_columns - 1, 1)
        weights[:, empty] = 0.0
        weights[np.rint(fraction * (n_rows - 1)).astype(int), np.flatnonzero(empty)] = 1.0
        totals = weights.sum(axis=0)
    return weights / totals
