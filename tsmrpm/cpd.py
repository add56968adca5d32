"""Non-rigid Coherent Point Drift (Myronenko and Song, IEEE TPAMI 2010; the algorithm of Fig. 4).

The source points y_m (M, D) are the centroids of a Gaussian mixture, the target points x_n
(N, D) its data, and EM moves the centroids by a displacement field

    v(z) = sum_m G(z, y_m) W_m,   G(z, y) = exp(-|z - y|^2 / (2 beta^2)),

so that the warped source T = Y + G W fits the target. Motion coherence, lambda / 2
tr(W^T G W), keeps the field smooth, and a uniform component of weight w absorbs outliers.
Equation references are to Fig. 4 of the paper, which states every step used here. The map
z -> z + v(z) and its Jacobian I + dv/dz are defined everywhere, so gripper poses are carried
through it as through a thin plate spline (Eq. 8-9 of Tang et al.; see
`tsmrpm.cpd_transfer`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from tsmrpm._distances import squared_distances
from tsmrpm._validation import as_config, as_points, check_config_fields

# Largest accepted CPDConfig.max_iterations: EM needs tens to hundreds; more is a typo.
MAX_ITERATIONS = 100_000
# EM stops (converged) once sigma^2 falls below this fraction of its initial value: every
# centroid then sits on its data point to about 1e-6 of the clouds' spread.
_SIGMA2_FLOOR = 1e-12
# A centroid whose posterior mass P1_m is below this keeps its own position as its target.
_NO_MASS = 1e-12


@dataclass(frozen=True)
class CPDConfig:
    """Settings of non-rigid CPD.

    The defaults suit ropes of about 20 nodes and 40 cm given in metres, as the benchmark
    registers them (the demonstrated equal-sided L onto test Ls bent at 45 to 135 degrees,
    moved by up to 28 cm and turned by up to 45 degrees): the kernel of the CPD authors' code
    (beta = 2 in units of the clouds' size; lambda = 2 as pycpd, where the authors' code has
    3, which made no difference here), with no outlier component. On 200 such states they
    kept the ends and the order of the rope (the row argmax of the root and of the free end
    within one node of theirs, never stepping back by more than one node) in 89% of them,
    against 72% for beta = 1 and 78% for w = 0.1 (the authors' default): a narrower kernel
    lets the rope fold, and an outlier weight lets the mixture give up the far end, where
    the ropes differ most. Those clouds have no spurious points; take w = 0.1 where they do.
    EM then stops after about 30 iterations, a few milliseconds.

    Attributes
    ----------
    w : float
        Weight of the uniform outlier component, 0 <= w < 1.
    beta : float
        Width of the Gaussian kernel G, a length (see `normalize`): with
        normalization, 2 is twice the source's RMS radius (about 20 cm for the rope). Smaller
        values allow more local deformation.
    lam : float
        lambda > 0, the weight of the motion coherence term lambda / 2 tr(W^T G W):
        larger values give smoother displacements. Its unit is 1 / length^2.
    max_iterations : int
        Cap on the EM iterations, 1 .. 100000 (`MAX_ITERATIONS`); 150 as the authors' code.
    tol : float
        EM stops once sigma^2 changes by no more than this in one iteration (pycpd's rule), a
        length^2: with normalization, 1e-6 is a millionth of the source's squared RMS radius.
        0 runs all `max_iterations`, unless sigma^2 collapses to 1e-12 of its initial value
        (an exact fit), which also stops EM.
    normalize : bool
        True (the CPD paper's practice): both clouds are shifted by the source's centroid and
        scaled by the source's RMS radius before registration, so `beta`, `lam` and `tol` are
        relative to the source's size and results do not depend on the units or the origin.
        One shift and one scale serve both clouds (the paper normalises each cloud on its
        own, which adds a scaling to the map), so the result stays a displacement field z ->
        z + v(z) in the caller's units. False: `beta`, `lam` and `tol` are in the clouds' own
        units, as in pycpd.
    """

    w: float = 0.0
    beta: float = 2.0
    lam: float = 2.0
    max_iterations: int = 150
    tol: float = 1e-6
    normalize: bool = True

    def __post_init__(self):
        check_config_fields(
            self,
            positive=("beta", "lam"),
            non_negative=("w", "tol"),
            integers={"max_iterations": 1},
        )
        if not self.w < 1:
            raise ValueError(f"CPDConfig.w must lie in [0, 1), got {self.w!r}.")
        if self.max_iterations > MAX_ITERATIONS:
            raise ValueError(
                f"CPDConfig.max_iterations must be at most {MAX_ITERATIONS}, "
                f"got {self.max_iterations!r}."
            )
        if not isinstance(self.normalize, bool):
            raise ValueError(f"CPDConfig.normalize must be a bool, got {self.normalize!r}.")


@dataclass(frozen=True)
class CPDTransform:
    """The map z -> z + v(z) of a CPD registration, in the caller's units.

    Attributes
    ----------
    centers : (M, D) array
        The source points y_m, the kernel centres.
    weights : (M, D) array
        W, the kernel weights: v(z) = sum_m exp(-|z - y_m|^2 / (2 beta^2)) W_m.
    beta : float
        Kernel width in the caller's units (`CPDConfig.beta` times the normalising scale).
    """

    centers: np.ndarray
    weights: np.ndarray
    beta: float

    @property
    def dim(self) -> int:
        """Dimension D of the space."""
        return self.centers.shape[1]

    def _kernel(self, points: np.ndarray) -> np.ndarray:
        """G(z_k, y_m) : (K, M)."""
        return np.exp(-squared_distances(points, self.centers) / (2 * self.beta**2))

    def displacement(self, points) -> np.ndarray:
        """v(z) at `points` : (K, D) array; returns (K, D)."""
        points = as_points(points, "points", dim=self.dim)
        return self._kernel(points) @ self.weights

    def displacement_jacobian(self, points) -> np.ndarray:
        """dv/dz at `points` : (K, D) array; (K, D, D) with J[k, a, b] = dv_a / dz_b."""
        points = as_points(points, "points", dim=self.dim)
        offsets = points[:, None, :] - self.centers[None, :, :]  # (K, M, D)
        # d G(z, y_m) / dz = -(z - y_m) / beta^2 G(z, y_m); v_a = sum_m G(z, y_m) W_ma.
        gradients = -offsets * (self._kernel(points) / self.beta**2)[:, :, None]
        return np.einsum("ma,kmb->kab", self.weights, gradients)

    def __call__(self, points) -> np.ndarray:
        """z + v(z) at `points` : (K, D) array; returns (K, D)."""
        points = as_points(points, "points", dim=self.dim)
        return points + self.displacement(points)

    def jacobian(self, points) -> np.ndarray:
        """Jacobian I + dv/dz of z -> z + v(z) at `points` : (K, D); (K, D, D), J[k, a, b] =
        d(z + v)_a / dz_b, as `tsmrpm.TPS.jacobian`."""
        return np.eye(self.dim) + self.displacement_jacobian(points)


@dataclass(frozen=True)
class CPDRegistration:
    """Result of `cpd`, in the caller's units.

    Attributes
    ----------
    transform : CPDTransform
        z -> z + v(z), taking the source onto the target; evaluate it, its displacement and
        their Jacobians at any points.
    warped : (M, D) array
        T = Y + G W, the warped source points (Fig. 4); equal to ``transform(source)`` up to
        rounding.
    correspondence : (M, N) array
        The posteriors P[m, n] = P(m | x_n) (the E-step of Fig. 4) at the returned `warped`
        and `sigma2`: row m is source point m, column n target point n. Each column sums to 1
        minus the posterior of the outlier component; rows are not normalised. Oriented as
        `tsmrpm.Registration.correspondence`, so a row's argmax is a source point's
        match, as in Eq. (11) of Tang et al.
    correspondence_targets : (M, D) array
        sum_n P[m, n] x_n / sum_n P[m, n], where the mixture puts each source point; a source
        point with no posterior mass (below 1e-12) keeps its warped position.
    sigma2 : float
        The final variance sigma^2 of the mixture (a length^2).
    iterations : int
        EM iterations run.
    converged : bool
        True when EM stopped by `CPDConfig.tol` (or because sigma^2 collapsed onto an exact
        fit) before `CPDConfig.max_iterations`.
    """

    transform: CPDTransform
    warped: np.ndarray
    correspondence: np.ndarray
    correspondence_targets: np.ndarray
    sigma2: float
    iterations: int
    converged: bool


def cpd(source, target, config: CPDConfig = CPDConfig()) -> CPDRegistration:
    """Register `source` onto `target` by non-rigid Coherent Point Drift (Fig. 4).

    Parameters
    ----------
    source : (M, D) array
        Points y_m that move (the mixture's centroids), D = 2 or 3.
    target : (N, D) array
        Points x_n (the data); N may differ from M.
    config : CPDConfig
        Settings of the registration.

    Returns
    -------
    CPDRegistration
        The warped source, the displacement field and the correspondence.

    The initial sigma^2 is sum_mn |x_n - y_m|^2 / (D M N) and EM starts from W = 0, as in
    Fig. 4 (and pycpd). With ``normalize=False`` and the same settings the warped points
    match pycpd's ``DeformableRegistration(X=target, Y=source, alpha=lam, beta=beta, w=w)``
    to rounding.
    """
    config = as_config(config, CPDConfig)
    source = as_points(source, "source")
    target = as_points(target, "target", dim=source.shape[1])
    shift, scale = np.zeros(source.shape[1]), 1.0
    if config.normalize:
        shift = source.mean(axis=0)
        radius = float(np.sqrt(np.mean(np.sum((source - shift) ** 2, axis=1))))
        scale = radius if radius > 0 else 1.0
    else:
        _warn_if_units_look_wrong(source, target, config)
    fit = _expectation_maximization((source - shift) / scale, (target - shift) / scale, config)
    # Back to the caller's units: v(z) = scale * v_n((z - shift) / scale) is again a Gaussian
    # field on the source, of width beta * scale and weights scale * W.
    warped = shift + scale * fit.warped
    return CPDRegistration(
        transform=CPDTransform(
            centers=source.copy(), weights=scale * fit.weights, beta=config.beta * scale
        ),
        warped=warped,
        correspondence=fit.correspondence,
        correspondence_targets=_correspondence_targets(fit.correspondence, target, warped),
        sigma2=fit.sigma2 * scale**2,
        iterations=fit.iterations,
        converged=fit.converged,
    )


@dataclass(frozen=True)
class _Fit:
    """What EM returns, in the units it ran in."""

    weights: np.ndarray
    warped: np.ndarray
    correspondence: np.ndarray
    sigma2: float
    iterations: int
    converged: bool


def _expectation_maximization(y: np.ndarray, x: np.ndarray, config: CPDConfig) -> _Fit:
    """Fig. 4 on checked clouds: y (M, D) the centroids, x (N, D) the data."""
    n_source, dim = y.shape
    kernel = np.exp(-squared_distances(y, y) / (2 * config.beta**2))  # G
    # sigma^2 = sum_mn |x_n - y_m|^2 / (D N M) and W = 0 (Fig. 4, initialisation).
    sigma2 = float(np.sum(squared_distances(y, x))) / (dim * n_source * len(x))
    floor = _SIGMA2_FLOOR * sigma2
    weights, warped = np.zeros_like(y), y.copy()
    iterations, converged = 0, False
    while iterations < config.max_iterations and not converged:
        posteriors = _posteriors(warped, x, sigma2, config.w)  # E-step
        mass = posteriors.sum(axis=1)  # P1
        # M-step: (G + lambda sigma^2 d(P1)^-1) W = d(P1)^-1 P X - Y, multiplied through by
        # d(P1) (as pycpd does) so that a centroid without mass (P1_m = 0) keeps it regular.
        system = mass[:, None] * kernel + config.lam * sigma2 * np.eye(n_source)
        weights = np.linalg.solve(system, posteriors @ x - mass[:, None] * y)
        warped = y + kernel @ weights  # T = Y + G W
        # sigma^2 = (tr(X^T d(P^T 1) X) - 2 tr((P X)^T T) + tr(T^T d(P1) T)) / (N_P D), summed
        # as sum_mn p_mn |x_n - t_m|^2: the three traces cancel badly once T is near X.
        residual = float(np.sum(posteriors * squared_distances(warped, x)))
        previous, sigma2 = sigma2, residual / (max(float(mass.sum()), _NO_MASS) * dim)
        iterations += 1
        converged = abs(sigma2 - previous) <= config.tol or sigma2 <= floor
        sigma2 = max(sigma2, floor)
    correspondence = _posteriors(warped, x, sigma2, config.w)
    return _Fit(weights, warped, correspondence, sigma2, iterations, converged)


def _posteriors(warped: np.ndarray, x: np.ndarray, sigma2: float, w: float) -> np.ndarray:
    """The E-step of Fig. 4, P[m, n] = exp(-|x_n - t_m|^2 / 2 sigma^2) / (sum_k exp(-|x_n -
    t_k|^2 / 2 sigma^2) + c) with c = (2 pi sigma^2)^(D/2) w / (1 - w) M / N, in the log
    domain: a tiny sigma^2 leaves each column on its nearest centroid instead of 0 / 0."""
    n_source, dim = warped.shape
    log_kernel = -squared_distances(warped, x) / (2 * sigma2)  # (M, N)
    peak = log_kernel.max(axis=0)
    log_denominator = peak + np.log(np.sum(np.exp(log_kernel - peak), axis=0))
    if w > 0:
        log_c = 0.5 * dim * np.log(2 * np.pi * sigma2) + np.log(w / (1 - w) * n_source / len(x))
        log_denominator = np.logaddexp(log_denominator, log_c)
    return np.exp(log_kernel - log_denominator)


def _correspondence_targets(
    correspondence: np.ndarray, target: np.ndarray, warped: np.ndarray
) -> np.ndarray:
    """P X / P1 row by row; rows without mass keep their warped point."""
    mass = correspondence.sum(axis=1)
    has_mass = mass > _NO_MASS
    safe = np.where(has_mass, mass, 1.0)
    return np.where(has_mass[:, None], correspondence @ target / safe[:, None], warped)


def _warn_if_units_look_wrong(source: np.ndarray, target: np.ndarray, config: CPDConfig) -> None:
    extent = max(np.ptp(source, axis=0).max(), np.ptp(target, axis=0).max())
    if extent > 0 and not 1e-2 <= extent / config.beta <= 1e2:
        warnings.warn(
            f"The clouds span {extent:.3g} units but CPDConfig.beta = {config.beta:.3g}: with "
            "normalize=False, beta is in the clouds' units. Convert the clouds, or use "
            "CPDConfig(normalize=True) to make beta relative to their size.",
            UserWarning,
            stacklevel=3,
        )
