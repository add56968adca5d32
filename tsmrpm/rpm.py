"""TPS-RPM: robust point matching with thin plate splines and deterministic annealing (Eq. 1-7)."""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np

from tsmrpm._distances import squared_distances
from tsmrpm._validation import (
    MAX_MAGNITUDE,
    MIN_POSITIVE,
    as_config,
    as_points,
    check_config_fields,
    first_non_finite,
    is_real_number,
)
from tsmrpm.rotations import nearest_rotation, rotation_about
from tsmrpm.tps import TPS, TPSBasis, check_fit_scales, rms_radius

# Below this the log-domain kernel is treated as zero (exp(-700) is near the double limit).
_LOG_FLOOR = -700.0
# Relative margin by which a later rigid start must beat an earlier one.
_TIE = 1e-6
# Guards the normalisations against a row or column left empty by `fixed_pairs`.
_TINY = 1e-300
BACKENDS = ("auto", "compiled", "numpy")
# Bounds on RPMConfig's counts: a registration's work is (steps x inner iterations x starts)
# correspondence updates of up to `sinkhorn_iterations` normalisations each. The paper's schedule
# has 118 steps of 1 update, from 1 start.
MAX_ANNEALING_STEPS = 10_000
MAX_INNER_ITERATIONS = 100
MAX_SINKHORN_ITERATIONS = 10_000
MAX_ROTATION_STARTS = 360


@dataclass(frozen=True)
class RPMConfig:
    """Settings of TPS-RPM. The defaults are the paper's schedule (Section V), in metres.

    Attributes
    ----------
    T0 : float
        Initial temperature (length^2): Eq. (4) spreads each correspondence over about sqrt(T).
    lam0 : float
        Initial bending regularisation lambda of Eq. (6).
    rate : float
        Annealing rate in (0, 1): T and lambda are multiplied by it after every step.
    T_min : float
        Annealing stops once T <= T_min (the paper's 1e-5 gives 118 steps).
    lam_min : float
        Floor on lambda during annealing. 0 follows the paper; a small floor stops the far part
        of a rope from folding back as lambda falls towards 2e-4.
    inner_iterations : int
        Correspondence/TPS updates per temperature (the paper: 1).
    outlier_distance : float
        A point farther than this from every point of the other cloud goes, as T falls, to the
        outlier row or column of Eq. (2): its entry there is exp(-outlier_distance^2 / 2T) / T.
    sinkhorn_iterations : int
        Cap on the alternating row/column normalisations per correspondence update.
    sinkhorn_tol : float
        Normalisation stops once every row and column sum is within this of 1.
    affine_regularization : float
        Pull of the TPS's linear part A towards the nearest proper rotation R, relative to
        lambda: every fit adds affine_regularization * lambda * |A - R|^2, with R the rotation
        of the previous step's A. It keeps the map from shearing, collapsing or reflecting the
        cloud (a reflection is how a symmetric L gets its ends swapped) without favouring any
        orientation. 0 leaves the affine part free, as the paper.
    rotation_starts : int
        Number of rigid initialisations tried: the source is rotated about its centroid by
        k * 360 / rotation_starts degrees (about the normal of its best-fit plane in 3D) and
        moved onto the target's centroid, and the annealing is run from each; the registration
        with the lowest objective wins. 1 starts from the identity, as the paper.
    start_pruning : tuple of (temperature, margin)
        Stages at which losing starts stop: at the first step whose temperature is at or below
        a stage's, every start whose Eq. (1) without its entropy term (data term plus lambda
        times the bending energy) exceeds the lowest by more than `margin` (relative) is
        dropped. The default drops starts more than 5% behind at T = 0.04 (step 4 of the
        paper's 118) and keeps only the best at T = 0.0015 (step 49): on all 7350 grid states
        it returns the registration of running every start to the end (within 3e-16), in half
        the time. ``()`` runs every start through the whole schedule.
    balance_cloud : bool
        A target with more points than the source is taken as a cloud sampled along the
        source's shape, as a camera sees a rope: each target point's column of M then sums (with
        the outlier row) to the share of the source's mass that the length of rope it stands
        for carries, instead of 1. Without it the assignment favours the cloud's denser parts
        and leaves its ends, and the warped source slides along the cloud. False: every column
        sums to 1, as before version 0.3.
    density_bandwidth : float
        Width of the Gaussian that counts a cloud point's neighbours for `balance_cloud`, in
        units of the source's node spacing (the median distance to the nearest neighbour).
        On the measured rope clouds 0.5 lost occluded ones (79% good against 92%), and 0.75
        and 1 were within four in a hundred of each other on every family.
    thin_cloud : float
        A cloud (more points than the source) is annealed on farthest-point samples spaced by
        this many node spacings, each the mean of the points nearest it and carrying their
        mass; the last correspondence and the objective are then taken on the whole cloud.
        0 anneals on the whole cloud: slower (2.4 times on 500 points), as often good on the
        measured rope clouds, and with warped nodes a median 2 mm (at most about 1 cm) from
        the thinned registration's.
    normalize : bool
        False: T, lambda and outlier_distance are in the clouds' own units (metres for the
        paper's schedule). True: the clouds are first scaled so that the source's RMS radius is
        `normalized_radius`, which makes the schedule relative to the clouds' size.
    normalized_radius : float
        The RMS radius used when `normalize` is True; the default is that of the paper's 40 cm
        L-shaped rope in metres, so the same schedule serves clouds of any unit.
    backend : {"auto", "compiled", "numpy"}
        How the annealing runs; the result is the same up to rounding (about 1e-13). "numpy" is
        the reference implementation in this module. "compiled" is the same algorithm compiled
        by numba (`tsmrpm._compiled`), 10-40 times faster on ropes of tens of points; it
        raises ImportError without numba. "auto" takes "compiled" when numba imports, else
        "numpy".

    Bounds, checked on construction (ValueError naming the field): the positive settings (T0,
    T_min, outlier_distance, sinkhorn_tol, normalized_radius) lie in [1e-150, 1e150], the
    non-negative ones (lam0, lam_min, affine_regularization) in [0, 1e150], as every number the
    library takes (see `tsmrpm._validation`); affine_regularization times the largest
    lambda is at most 1e150; the schedule has at most MAX_ANNEALING_STEPS (10,000) steps;
    inner_iterations <= 100, sinkhorn_iterations <= 10,000 and rotation_starts <= 360.
    """

    T0: float = 0.05
    lam0: float = 1.0
    rate: float = 0.93
    T_min: float = 1e-5
    lam_min: float = 0.0
    inner_iterations: int = 1
    outlier_distance: float = 0.1
    sinkhorn_iterations: int = 30
    sinkhorn_tol: float = 1e-3
    affine_regularization: float = 1.0
    rotation_starts: int = 4
    start_pruning: tuple[tuple[float, float], ...] = ((0.04, 0.05), (0.0015, 0.0))
    balance_cloud: bool = True
    density_bandwidth: float = 1.0
    thin_cloud: float = 0.25
    normalize: bool = False
    normalized_radius: float = 0.1
    backend: str = "auto"

    def __post_init__(self):
        check_config_fields(
            self,
            positive=(
                "T0",
                "T_min",
                "outlier_distance",
                "sinkhorn_tol",
                "normalized_radius",
                "density_bandwidth",
            ),
            non_negative=("lam0", "lam_min", "affine_regularization", "thin_cloud"),
            integers={
                "inner_iterations": (1, MAX_INNER_ITERATIONS),
                "sinkhorn_iterations": (1, MAX_SINKHORN_ITERATIONS),
                "rotation_starts": (1, MAX_ROTATION_STARTS),
            },
        )
        if not (is_real_number(self.rate) and 0 < self.rate < 1):
            raise ValueError(f"RPMConfig.rate must lie in (0, 1), got {self.rate!r}.")
        if self.T_min >= self.T0:
            raise ValueError(
                f"RPMConfig.T_min must be smaller than T0, got T_min={self.T_min!r} >= "
                f"T0={self.T0!r}."
            )
        # T_min / T0 >= 1e-300 (both within [1e-150, 1e150]), so n_steps is a finite count.
        if self.n_steps > MAX_ANNEALING_STEPS:
            raise ValueError(
                f"RPMConfig.rate, T0 and T_min give {self.n_steps} annealing steps, more than "
                f"the {MAX_ANNEALING_STEPS} allowed (the paper's schedule has 118): lower the "
                "rate or raise T_min."
            )
        # The pull on the affine part weighs affine_regularization * lambda (Eq. 6 as fitted).
        pull = self.affine_regularization * max(self.lam0, self.lam_min)
        if pull > MAX_MAGNITUDE:
            raise ValueError(
                "RPMConfig.affine_regularization times the largest lambda (lam0 or lam_min) "
                f"must be at most {MAX_MAGNITUDE:g}, got {pull:.3g}."
            )
        object.__setattr__(self, "start_pruning", _checked_pruning(self.start_pruning))
        for name in ("normalize", "balance_cloud"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"RPMConfig.{name} must be a bool, got {getattr(self, name)!r}.")
        if not isinstance(self.backend, str) or self.backend not in BACKENDS:
            raise ValueError(f"RPMConfig.backend must be one of {BACKENDS}, got {self.backend!r}.")

    def pruning_steps(self) -> list[tuple[int, float]]:
        """(step, margin) of each `start_pruning` stage: the first step whose temperature is at
        or below the stage's, in order; stages past the schedule's end are left out."""
        temperatures = self.schedule()[0]
        stages: list[tuple[int, float]] = []
        for temperature, margin in self.start_pruning:
            step = int(np.searchsorted(-temperatures, -temperature))
            if step < self.n_steps and (not stages or step > stages[-1][0]):
                stages.append((step, margin))
        return stages

    @property
    def n_steps(self) -> int:
        """Number of annealing steps: temperatures T0 * rate^k for k = 0 .. n_steps - 1."""
        return int(np.floor(np.log(self.T_min / self.T0) / np.log(self.rate))) + 1

    def schedule(self) -> tuple[np.ndarray, np.ndarray]:
        """Temperatures and lambdas of every annealing step, each (n_steps,)."""
        powers = self.rate ** np.arange(self.n_steps)
        return self.T0 * powers, np.maximum(self.lam0 * powers, self.lam_min)


def _checked_pruning(stages) -> tuple[tuple[float, float], ...]:
    """`start_pruning` as a tuple of (temperature, margin) pairs, or ValueError."""
    expected = "a sequence of (temperature > 0, margin >= 0) pairs"
    try:
        pairs = tuple((stage[0], stage[1]) for stage in stages if len(stage) == 2)
        complete = len(pairs) == len(stages)
    except (TypeError, IndexError, KeyError):
        complete = False
    if not complete or not all(
        is_real_number(t) and is_real_number(m) and t > 0 and m >= 0 for t, m in pairs
    ):
        raise ValueError(f"RPMConfig.start_pruning must be {expected}, got {stages!r}.")
    return tuple((float(t), float(m)) for t, m in pairs)


@dataclass(frozen=True)
class Registration:
    """Result of `tps_rpm`.

    Attributes
    ----------
    transform : TPS
        f, taking source points onto the target.
    correspondence : (N, N') array
        The soft correspondence M of the last step, outlier row and column removed.
    objective : float
        Eq. (1) at the last step: data_term + lam * bending_energy + T * sum m log m. The paper
        uses it as the shape distortion between two clouds (units of length^2).
    data_term : float
        sum_ij m_ij |y_j - f(x_i)|^2 (length^2).
    bending_energy : float
        ||f||^2_TPS as tr(W^T K W).
    temperature : float
        T of the last step.
    regularization : float
        lambda of the last step.
    n_iter : int
        Correspondence/TPS updates performed (steps * inner iterations) for the chosen start.
    start : int
        Index of the rigid initialisation that won, in the order of `RPMConfig.rotation_starts`
        (0: no rotation).
    """

    transform: TPS
    correspondence: np.ndarray
    objective: float
    data_term: float
    bending_energy: float
    temperature: float
    regularization: float
    n_iter: int
    start: int


def tps_rpm(source, target, config: RPMConfig = RPMConfig(), fixed_pairs=None) -> Registration:
    """Register `source` onto `target` by TPS-RPM (Chui and Rangarajan; the paper's Eq. 1-7).

    Parameters
    ----------
    source : (N, n) array
        Points x_i, n = 2 or 3, N >= n + 1.
    target : (N', n) array
        Points y_j, N' >= n + 1; N' may differ from N. A target with more points than the
        source is a cloud (see `RPMConfig.balance_cloud` and `thin_cloud`).
    config : RPMConfig
        Annealing schedule and robustness settings.
    fixed_pairs : sequence of (i, j), optional
        Known correspondences: row i and column j of M are held at the indicator of (i, j),
        e.g. ``[(0, 0)]`` to anchor a rope's fixed root.

    Returns
    -------
    Registration

    Raises
    ------
    TypeError
        If `config` is not an RPMConfig.
    ValueError
        Naming the argument, for clouds the library does not take (see
        `tsmrpm._validation`: real, finite, coordinates at most 1e150 in magnitude), and
        for clouds whose scales would make the registration overflow: in the schedule's units
        (after `normalize`) the clouds must lie within 1e150 of the source's centroid and
        lambda over the source's RMS radius^2 (radius in 3D) be at most 1e300. A registration
        is never returned with a non-finite number in it.
    """
    config = as_config(config, RPMConfig)
    source = as_points(source, "source")
    dim = source.shape[1]
    if source.shape[0] < dim + 1:
        raise ValueError(
            f"Expected `source` to have at least {dim + 1} points for a {dim}D TPS, "
            f"got {source.shape[0]}."
        )
    target = as_points(target, "target", dim=dim)
    if target.shape[0] < dim + 1:
        raise ValueError(
            f"Expected `target` to have at least {dim + 1} points to carry a {dim}D TPS, got "
            f"{target.shape[0]}: fewer would let every source point collapse onto them."
        )
    pairs = _check_pairs(fixed_pairs, source.shape[0], target.shape[0])

    x, y, shift, scale = _normalised_clouds(source, target, config)
    whole = annealed = _Target(y, 1.0, pairs)
    if len(y) > len(x):  # a cloud
        spacing = node_spacing(x)
        if config.balance_cloud:
            whole = annealed = _Target(y, _capacity(config, spacing, y, pairs), pairs)
        if config.thin_cloud > 0:
            annealed = whole.thinned(config.thin_cloud * spacing)

    starts = _rigid_starts(x, annealed.points, config.rotation_starts)
    candidates = _anneal(x, annealed, starts, config, whole)
    best_start, best = candidates[0]
    for start, candidate in candidates[1:]:
        # Symmetric clouds tie up to rounding; the start with the smaller rotation keeps them.
        if candidate.objective < best.objective - _TIE * abs(best.objective):
            best_start, best = start, candidate
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is raised by _finite
        registration = _to_caller_units(best, best_start, shift, scale, dim)
    return _finite(registration, x, y, scale)


def _normalised_clouds(source: np.ndarray, target: np.ndarray, config: RPMConfig):
    """The clouds in the schedule's units, x = (source - shift) / scale and y likewise, with
    `shift` and `scale`; ValueError where the fits or the results would not be finite."""
    shift = source.mean(axis=0)
    scale = 1.0
    if config.normalize:
        radius = float(np.sqrt(np.mean(np.sum((source - shift) ** 2, axis=1))))
        scale = radius / config.normalized_radius if radius > 0 else 1.0
        # Results are scaled back by up to scale^2.
        if not MIN_POSITIVE <= scale <= MAX_MAGNITUDE:
            raise ValueError(
                f"Expected `source` to have an RMS radius ({radius:.3g}) within a factor "
                f"{MAX_MAGNITUDE:g} of RPMConfig.normalized_radius ({config.normalized_radius!r})."
            )
    else:
        _warn_if_units_look_wrong(source, target, config)
    x = (source - shift) / scale
    y = (target - shift) / scale
    for cloud, name in ((x, "source"), (y, "target")):
        if scale != 1.0 and np.abs(cloud).max() > MAX_MAGNITUDE:
            raise ValueError(
                f"Expected `{name}` within {MAX_MAGNITUDE:g} of the source's centroid in the "
                f"schedule's units (the source scaled to RMS radius {config.normalized_radius!r}),"
                f" got {np.abs(cloud).max():.3g}."
            )
    lam = max(config.lam0, config.lam_min)
    check_fit_scales(
        rms_radius(x),
        x.shape[1],
        "source",
        ("RPMConfig.lam0 (or lam_min)", lam),
        ("RPMConfig.affine_regularization times lambda", config.affine_regularization * lam),
    )
    return x, y, shift, scale


def _finite(registration: Registration, x: np.ndarray, y: np.ndarray, scale: float):
    """`registration`, or ValueError if any of its numbers is not finite."""
    field = first_non_finite(registration)
    if field is not None:
        raise ValueError(
            "Expected `source`, `target` and `config` at scales that register finitely: the "
            f"registration's {field} is not finite in the clouds' units. The source's RMS radius "
            f"is {scale * rms_radius(x):.3g} and the target lies up to "
            f"{scale * np.abs(y).max():.3g} from its centroid; the schedule's results are scaled "
            f"back by {scale:.3g}^2. Express the clouds in the schedule's units (or use "
            "RPMConfig(normalize=True)), or use a smaller lam0, lam_min or T0."
        )
    return registration


def _check_pairs(fixed_pairs, n_source: int, n_target: int) -> np.ndarray:
    if fixed_pairs is None:
        return np.zeros((0, 2), dtype=int)
    try:
        pairs = np.asarray(fixed_pairs)
    except (TypeError, ValueError):  # ragged
        pairs = np.asarray(None)
    if pairs.size == 0 and pairs.dtype.kind != "O":
        return np.zeros((0, 2), dtype=int)
    if pairs.ndim != 2 or pairs.shape[1] != 2 or not np.issubdtype(pairs.dtype, np.integer):
        got = (
            f"{pairs.shape} of {pairs.dtype}"
            if pairs.dtype.kind != "O"
            else "a ragged or non-numeric " + type(fixed_pairs).__name__
        )
        raise ValueError(f"Expected `fixed_pairs` to be integer pairs of shape (K, 2), got {got}.")
    if np.any(pairs < 0) or np.any(pairs[:, 0] >= n_source) or np.any(pairs[:, 1] >= n_target):
        raise ValueError(
            f"Expected `fixed_pairs` rows (i, j) with 0 <= i < {n_source} and 0 <= j < {n_target}."
        )
    if len(set(pairs[:, 0])) < len(pairs) or len(set(pairs[:, 1])) < len(pairs):
        raise ValueError("Expected `fixed_pairs` to use each source and target index once.")
    return pairs.astype(int)


def _warn_if_units_look_wrong(source: np.ndarray, target: np.ndarray, config: RPMConfig) -> None:
    extent = max(np.ptp(source, axis=0).max(), np.ptp(target, axis=0).max())
    width = np.sqrt(config.T0)
    if extent > 0 and not 1e-2 <= extent / width <= 1e2:
        warnings.warn(
            f"The clouds span {extent:.3g} units but sqrt(T0) = {width:.3g}: the schedule is in "
            "the clouds' units (metres for the paper's defaults). Convert the clouds, or use "
            "RPMConfig(normalize=True) to make the schedule relative to their size.",
            UserWarning,
            stacklevel=3,
        )


def _rigid_starts(x: np.ndarray, y: np.ndarray, count: int) -> list[TPS]:
    """Initial transforms: rotations about the source centroid, moved onto the target's centroid,
    smallest rotation first (0, +step, -step, ...)."""
    dim = x.shape[1]
    if count == 1:
        return [TPS.identity(dim)]
    axis = np.array([0.0, 0.0, 1.0])
    if dim == 3:
        axis = np.linalg.svd(x - x.mean(axis=0))[2][-1]
    starts = []
    angles = 2 * np.pi * np.arange(count) / count
    wrapped = np.angle(np.exp(1j * angles))
    for angle in angles[np.lexsort((-wrapped, np.abs(wrapped)))]:
        rotation = rotation_about(axis, angle)[:dim, :dim]
        centre = x.mean(axis=0)
        starts.append(
            TPS(
                centers=np.zeros((0, dim)),
                weights=np.zeros((0, dim)),
                linear=rotation.T,
                translation=y.mean(axis=0) - centre @ rotation.T,
                shift=np.zeros(dim),
                scale=1.0,
            )
        )
    return starts


@dataclass(frozen=True)
class _Annealed:
    transform: TPS
    match: np.ndarray  # (N + 1, N' + 1) with outlier row and column
    objective: float
    data_term: float
    bending_energy: float
    temperature: float
    regularization: float
    n_iter: int


def node_spacing(points: np.ndarray) -> float:
    """The median distance from a point to its nearest neighbour."""
    squared = squared_distances(points, points)
    np.fill_diagonal(squared, np.inf)
    return float(np.sqrt(np.median(squared.min(axis=1))))


def _capacity(config: RPMConfig, spacing: float, target: np.ndarray, pairs: np.ndarray):
    """What each point of a cloud's column of M sums to with the outlier row (`balance_cloud`):
    the source's mass per length of rope (one node per `spacing`) times the length the point
    stands for, the inverse of its neighbours counted by a Gaussian of width w (a point on an
    even stretch of density rho has about sqrt(2 pi) w rho of them)."""
    width = config.density_bandwidth * spacing
    neighbours = np.exp(-squared_distances(target, target) / (2 * width * width)).sum(axis=1)
    capacity = np.minimum(1.0, np.sqrt(2 * np.pi) * width / (spacing * neighbours))
    capacity[pairs[:, 1]] = 1.0  # a known correspondence carries its whole row
    return capacity


@dataclass(frozen=True)
class _Target:
    """The target the annealing matches: its points, each column's capacity (a number, or one
    per point) and the known pairs into it."""

    points: np.ndarray
    capacity: float | np.ndarray
    pairs: np.ndarray

    def thinned(self, radius: float) -> _Target:
        """Farthest-point samples until every point lies within `radius` of one, each moved to
        the mean of the points nearest it and carrying their capacity; the points of known
        pairs are samples of their own, unmoved. Unchanged when no two points are that close."""
        cloud, pairs = self.points, self.pairs
        fixed = [int(j) for j in pairs[:, 1]]
        first = fixed or [int(np.argmax(np.sum((cloud - cloud.mean(axis=0)) ** 2, axis=1)))]
        samples = list(first)
        squared = squared_distances(cloud, cloud[samples])
        owner, nearest = squared.argmin(axis=1), squared.min(axis=1)
        while nearest.max() > radius * radius:
            sample = int(np.argmax(nearest))
            distance = squared_distances(cloud, cloud[[sample]])[:, 0]
            closer = distance < nearest  # strictly: a tie stays with the earlier sample
            owner[closer], nearest[closer] = len(samples), distance[closer]
            samples.append(sample)
        if len(samples) == len(cloud):
            return self
        owner[fixed] = np.arange(len(fixed))
        counts = np.bincount(owner, minlength=len(samples))
        means = (
            np.stack(
                [np.bincount(owner, cloud[:, a], len(samples)) for a in range(cloud.shape[1])],
                axis=1,
            )
            / counts[:, None]
        )
        means[: len(fixed)] = cloud[fixed]
        capacity = np.bincount(owner, np.broadcast_to(self.capacity, len(cloud)), len(samples))
        capacity = np.minimum(1.0, capacity)
        capacity[: len(fixed)] = 1.0
        thinned_pairs = np.column_stack([pairs[:, 0], np.arange(len(fixed))]).astype(int)
        return _Target(means, capacity, thinned_pairs.reshape(-1, 2))


def _anneal(
    x: np.ndarray, target: _Target, initials: list[TPS], config: RPMConfig, whole: _Target
) -> list[tuple[int, _Annealed]]:
    """Anneal from every initial transform onto `target`; (start index, result) for each start
    that ran the whole schedule (see `RPMConfig.start_pruning`), with the last correspondence
    and the objective taken on `whole`, the target before thinning."""
    y = target.points
    phases = _Phases(x, target, initials, config, _basis_of(x))
    temperatures, lambdas = phases.temperatures, phases.lambdas
    alive = list(range(len(initials)))
    done = 0
    for step, margin in config.pruning_steps():
        if len(alive) == 1:
            break
        matches = phases.run(done, step)
        done = step
        # Eq. (1) without its entropy term, which is about the same for every start at a high
        # temperature and would hide their differences.
        fits = []
        for k in range(len(alive)):
            state = _objective(
                phases.transform(k),
                matches[k],
                phases.warped[k],
                y,
                temperatures[step],
                lambdas[step],
                0,
            )
            fits.append(state.data_term + state.regularization * state.bending_energy)
        # Starts that tie up to rounding (a symmetric cloud) all go on, to the final tie rule.
        limit = min(fits) * (1.0 + margin + _TIE)
        kept = [k for k, fit in enumerate(fits) if fit <= limit]
        alive = [alive[k] for k in kept]
        phases.keep(kept)
    matches = phases.run(done, config.n_steps)
    if whole is not target:
        matches = _soft_correspondence(
            phases.warped, whole.points, temperatures[-1], config, whole.pairs, whole.capacity
        )
    n_iter = config.n_steps * config.inner_iterations
    return [
        (
            start,
            _objective(
                phases.transform(k),
                matches[k],
                phases.warped[k],
                whole.points,
                temperatures[-1],
                lambdas[-1],
                n_iter,
            ),
        )
        for k, start in enumerate(alive)
    ]


class _Phases:
    """The starts' annealing state, advanced through a range of steps at a time by the NumPy
    reference (lock-step, one batched correspondence update per step) or the compiled kernel;
    a run split at any step gives the same numbers as one run."""

    def __init__(self, x, target: _Target, initials, config, basis):
        self.x, self.config, self.basis = x, config, basis
        self.y, self.capacity, self.pairs = target.points, target.capacity, target.pairs
        self.compiled = _use_compiled(config.backend)
        self.temperatures, self.lambdas = config.schedule()
        dim, n = x.shape[1], x.shape[0]
        self.transforms = list(initials)
        self.linears = np.stack([t.linear for t in initials]).astype(float)
        self.translations = np.stack([t.translation for t in initials]).astype(float)
        self.weights = np.zeros((len(initials), n, dim))
        if self.compiled:
            self.warped = np.zeros((len(initials), n, dim))  # computed by the kernel at step 0
        else:
            self.warped = np.stack([t._values(x, "source") for t in initials])

    def keep(self, indices: list[int]) -> None:
        self.transforms = [self.transforms[k] for k in indices]
        self.linears, self.translations = self.linears[indices], self.translations[indices]
        self.weights, self.warped = self.weights[indices], self.warped[indices]

    def transform(self, k: int) -> TPS:
        if not self.compiled:
            return self.transforms[k]
        norm = self.basis.normalisation
        return TPS(
            centers=(self.basis.source - norm.shift) / norm.scale,
            weights=self.weights[k],
            linear=self.linears[k],
            translation=self.translations[k],
            shift=norm.shift,
            scale=norm.scale,
        )

    def run(self, first: int, stop: int) -> np.ndarray:
        """Steps first .. stop - 1; returns the correspondence (S, N + 1, N' + 1) at the
        temperature of step `stop` (the last step's at the schedule's end)."""
        if self.compiled:
            return self._run_compiled(first, stop)
        config, basis, y = self.config, self.basis, self.y
        temperatures, lambdas = self.temperatures, self.lambdas
        final = temperatures[min(stop, len(temperatures) - 1)]
        for temperature, lam in zip(temperatures[first:stop], lambdas[first:stop], strict=True):
            for _ in range(config.inner_iterations):
                matches = _soft_correspondence(
                    self.warped, y, temperature, config, self.pairs, self.capacity
                )
                for k, transform in enumerate(self.transforms):
                    targets, weights = _soft_targets(matches[k], self.warped[k], y)
                    self.transforms[k] = basis.fit(
                        targets,
                        lam,
                        weights,
                        config.affine_regularization * lam,
                        nearest_rotation(transform.linear),
                    )
                    self.warped[k] = basis.at_source(self.transforms[k])
        return _soft_correspondence(self.warped, y, final, config, self.pairs, self.capacity)

    def _run_compiled(self, first, stop) -> np.ndarray:
        config, basis, x = self.config, self.basis, self.x
        norm = basis.normalisation
        kernels = compiled_kernels()
        bending_root = np.ascontiguousarray(basis.bending_root)
        self.weights, self.linears, self.translations, self.warped, matches = kernels.anneal(
            np.ascontiguousarray(x),
            np.ascontiguousarray(self.y),
            np.ascontiguousarray(self.linears),
            np.ascontiguousarray(self.translations),
            np.ascontiguousarray(self.warped),
            np.ascontiguousarray(self.weights),
            first,
            stop,
            self.temperatures,
            self.lambdas,
            config.inner_iterations,
            float(config.outlier_distance),
            config.sinkhorn_iterations,
            float(config.sinkhorn_tol),
            np.broadcast_to(np.asarray(self.capacity, dtype=float), len(self.y)).copy(),
            float(config.affine_regularization),
            np.ascontiguousarray(self.pairs, dtype=np.int64).reshape(-1, 2),
            norm.shift,
            float(norm.scale),
            2 if x.shape[1] == 2 else 1,
            (basis.source - norm.shift) / norm.scale,
            basis.kernel_matrix,
            np.ascontiguousarray(basis.null_space),
            bending_root,
            kernels.bending_matrix(bending_root),
            np.ascontiguousarray(basis.design),
        )
        return matches


def _use_compiled(backend: str) -> bool:
    if backend == "numpy":
        return False
    if backend == "compiled":
        compiled_kernels()  # raises ImportError without numba
        return True
    return compiled_kernels(required=False) is not None


@functools.cache
def _load_compiled():
    try:
        from tsmrpm import _compiled
    except ImportError as error:
        return error
    return _compiled


def compiled_kernels(required: bool = True):
    """The compiled module `tsmrpm._compiled` (numba imported on first call), or None
    (`required` False) / ImportError (`required` True) when numba is not installed."""
    loaded = _load_compiled()
    if isinstance(loaded, ImportError):
        if required:
            raise ImportError(
                "RPMConfig(backend='compiled') needs numba: pip install numba, or use "
                "backend='numpy'."
            ) from loaded
        return None
    return loaded


@functools.lru_cache(maxsize=64)
def _cached_basis(shape: tuple[int, int], data: bytes) -> TPSBasis:
    return TPSBasis.of(np.frombuffer(data).reshape(shape))


def _basis_of(x: np.ndarray) -> TPSBasis:
    """TPSBasis.of(x), kept for the last few sources: registering one source against many
    targets sets it up once."""
    x = np.ascontiguousarray(x, dtype=float)
    return _cached_basis(x.shape, x.tobytes())


def _soft_correspondence(
    warped: np.ndarray,
    y: np.ndarray,
    temperature: float,
    config: RPMConfig,
    pairs: np.ndarray,
    capacity: float | np.ndarray = 1.0,
) -> np.ndarray:
    """Eq. (4) with the outlier row and column of Eq. (2), normalised by Sinkhorn iterations,
    for a stack of warped clouds (S, N, n).

    Returns (S, N + 1, N' + 1); rows 0..N-1 and columns 0..N'-1 sum to 1, the outlier row and
    column are free, and their shared corner is 0.
    """
    starts, n, m = len(warped), warped.shape[1], len(y)
    log_k = np.empty((starts, n + 1, m + 1))
    for start, points in enumerate(warped):
        log_k[start, :n, :m] = -squared_distances(points, y) / (2 * temperature)
    log_k[:, n, :] = log_k[:, :, m] = -(config.outlier_distance**2) / (2 * temperature)
    # The 1/T factor of Eq. (4) is common to every entry, outliers included, and cancels under
    # the normalisation; so do per-row and per-column factors of the inlier rows and columns,
    # which are removed first to keep exp() in range.
    log_k[:, :n] -= log_k[:, :n].max(axis=2, keepdims=True)
    log_k[:, :, :m] -= log_k[:, :, :m].max(axis=1, keepdims=True)
    kernel = np.exp(np.maximum(log_k, _LOG_FLOOR))
    kernel[log_k <= _LOG_FLOOR] = 0.0
    kernel[:, n, m] = 0.0
    if len(pairs):
        kernel[:, pairs[:, 0], :] = 0.0
        kernel[:, :, pairs[:, 1]] = 0.0
        kernel[:, pairs[:, 0], pairs[:, 1]] = 1.0
    # Sinkhorn on the scalings: M = diag(a) K diag(b), with the outlier row's a and the outlier
    # column's b held at 1 so that only the inlier rows and columns are normalised. A start
    # stops updating once its rows are normalised to the tolerance.
    row_scale, column_scale = np.ones((starts, n + 1)), np.ones((starts, m + 1))
    inlier_rows = np.ascontiguousarray(kernel[:, :n])
    inlier_columns = np.ascontiguousarray(kernel[:, :, :m].transpose(0, 2, 1))
    active = np.ones(starts, dtype=bool)
    rows, columns = row_scale[:, :n], column_scale[:, :m]  # views, updated in place
    row_mass, column_mass = np.empty((starts, n, 1)), np.empty((starts, m, 1))
    for _ in range(config.sinkhorn_iterations):
        np.matmul(inlier_rows, column_scale[:, :, None], out=row_mass)
        mass = row_mass[:, :, 0]
        active &= np.abs(rows * mass - 1).max(axis=1) >= config.sinkhorn_tol
        if not active.any():
            break
        np.maximum(mass, _TINY, out=mass)
        all_active = bool(active.all())
        if all_active:
            np.divide(1.0, mass, out=rows)
        else:
            rows[active] = 1.0 / mass[active]
        np.matmul(inlier_columns, row_scale[:, :, None], out=column_mass)
        mass = column_mass[:, :, 0]
        np.maximum(mass, _TINY, out=mass)
        if all_active:
            np.divide(capacity, mass, out=columns)
        else:
            columns[active] = capacity / mass[active]
    return row_scale[:, :, None] * kernel * column_scale[:, None, :]


def _soft_targets(match: np.ndarray, warped: np.ndarray, y: np.ndarray):
    """Targets y~_i of Eq. (6), normalised by each row's inlier mass, and that mass as weight.

    A row with (almost) all its mass on the outlier column keeps its current position.
    """
    inlier = match[:-1, :-1]
    mass = inlier.sum(axis=1)
    safe = np.where(mass > 1e-12, mass, 1.0)
    targets = np.where(mass[:, None] > 1e-12, inlier @ y / safe[:, None], warped)
    return targets, mass


def _objective(
    transform: TPS,
    match: np.ndarray,
    warped: np.ndarray,
    y: np.ndarray,
    temperature: float,
    lam: float,
    n_iter: int,
) -> _Annealed:
    """Eq. (1) at the given T and lambda, over the inlier block of M."""
    inlier = match[:-1, :-1]
    data_term = float(np.sum(inlier * squared_distances(warped, y)))
    bending = transform.bending_energy
    positive = inlier[inlier > 0]
    entropy = float(temperature * np.sum(positive * np.log(positive)))
    return _Annealed(
        transform=transform,
        match=match,
        objective=data_term + lam * bending + entropy,
        data_term=data_term,
        bending_energy=bending,
        temperature=temperature,
        regularization=lam,
        n_iter=n_iter,
    )


def _to_caller_units(
    result: _Annealed, start: int, shift: np.ndarray, scale: float, dim: int
) -> Registration:
    """Express a registration of the normalised clouds in the caller's coordinates."""
    t = result.transform
    # f(p) = shift + scale * g((p - shift) / scale) with g = t; compose the two normalisations.
    transform = TPS(
        centers=t.centers,
        weights=t.weights,
        linear=t.linear,
        translation=t.translation,
        shift=shift + scale * t.shift,
        scale=scale * t.scale,
    )
    power = 2 if dim == 2 else 1
    return Registration(
        transform=transform,
        correspondence=result.match[:-1, :-1].copy(),
        objective=result.objective * scale**2,
        data_term=result.data_term * scale**2,
        bending_energy=result.bending_energy * scale ** (2 - power),
        temperature=result.temperature * scale**2,
        regularization=result.regularization * scale**power,
        n_iter=result.n_iter,
        start=start,
    )
