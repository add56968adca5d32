"""Thin plate splines: fitting (Eq. 6-7 of the paper), evaluation, Jacobian and bending energy.

A TPS in n = 2 or 3 dimensions is

    f(x) = x A + t + sum_i w_i sigma(|x - x_i|)                                   (Eq. 7)

with the kernel sigma(r) = r^2 log r in 2D and sigma(r) = -r in 3D (the biharmonic Green's
functions, signed so that the bending energy tr(W^T K W) is non-negative), subject to the side
conditions [1 X]^T W = 0. Coordinates are shifted and scaled internally (by the source's centroid
and RMS radius), so a fit is unchanged by the units or the origin of the data.

Degenerate sources are handled by a rank-revealing least-squares solve. A straight rope is
collinear, so in 2D the affine block [1 X] loses rank and the affine map is undetermined across
the line; a planar cloud given as 3D points has the same defect out of its plane, and duplicate
points make the kernel matrix singular at zero regularisation. The solve returns, among all
minimisers, the one whose affine part is closest to the identity: undetermined directions are
left unchanged by f instead of being collapsed or blown up. Fits that are determined (the usual
case) are exact and unaffected by this choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tsmrpm._distances import distances
from tsmrpm._validation import (
    MAX_MAGNITUDE,
    MIN_POSITIVE,
    SUPPORTED_DIMS,
    as_array,
    as_points,
    as_scalar,
    first_non_finite,
)

# Relative singular-value cut-off of the rank-revealing solves.
_RANK_TOLERANCE = 1e-10


def kernel(distances: np.ndarray, dim: int) -> np.ndarray:
    """TPS kernel sigma(r): r^2 log r for dim 2 (0 at r = 0), -r for dim 3."""
    if dim == 2:
        with np.errstate(divide="ignore", invalid="ignore"):
            values = distances**2 * np.log(distances)
        return np.where(distances > 0, values, 0.0)
    return -distances


def _kernel_gradient_factor(distances: np.ndarray, dim: int) -> np.ndarray:
    """g(r) such that d sigma(|u - c|) / du = g(r) (u - c); 0 at r = 0 (a subgradient in 3D)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        values = 2.0 * np.log(distances) + 1.0 if dim == 2 else -1.0 / distances
    return np.where(distances > 0, values, 0.0)


def _kernel_power(dim: int) -> int:
    """Power of the scale by which the kernel (and so lambda) changes: 2 in 2D, 1 in 3D."""
    return 2 if dim == 2 else 1


# Largest weight (lambda, or the affine pull) in a fit's normalised units, weight / radius^power:
# the least-squares rows carry its square root, the compiled normal equations the weight times
# O(N) kernel sums.
MAX_NORMALISED_WEIGHT = MAX_MAGNITUDE**2


def check_fit_scales(
    radius: float,
    dim: int,
    source: str,
    regularization: tuple[str, float],
    affine: tuple[str, float],
) -> None:
    """Raise ValueError unless fits over a source of RMS `radius` are finite in its units.

    The source (called `source` in messages) must have radius 0 (coincident points, which are
    not rescaled) or at least MIN_POSITIVE; the weights `regularization` and `affine`, each
    (name, largest value), at most MAX_NORMALISED_WEIGHT once divided by radius^power (the
    kernel's power for lambda, 2 for the affine pull), as `TPSBasis.fit` divides them.
    """
    if radius == 0:
        return
    if radius < MIN_POSITIVE:
        raise ValueError(
            f"Expected `{source}` to have an RMS radius of 0 or at least {MIN_POSITIVE:g}, "
            f"got {radius:.3g}: a fit divides by its square."
        )
    for (name, value), power in ((regularization, _kernel_power(dim)), (affine, 2)):
        scaled = value / radius**power
        if scaled > MAX_NORMALISED_WEIGHT:
            raise ValueError(
                f"Expected {name} at most {MAX_NORMALISED_WEIGHT:g} in units of `{source}`'s RMS "
                f"radius ({radius:.3g}), got {scaled:.3g}: use a smaller weight or larger units."
            )


@dataclass(frozen=True)
class TPS:
    """A fitted thin plate spline x -> f(x) in R^n. Build it with `fit_tps`.

    Internally f(x) = shift + scale * g((x - shift) / scale), where g is a TPS in normalised
    coordinates with parameters `centers`, `weights`, `linear`, `translation`.

    Attributes
    ----------
    centers : (N, n) array
        Normalised source points (the kernel centres).
    weights : (N, n) array
        Kernel weights W of g, with [1 U]^T W = 0.
    linear : (n, n) array
        Linear part A of g, acting on row vectors (u A).
    translation : (n,) array
        Translation t of g.
    shift : (n,) array
        Centroid of the source points.
    scale : float
        RMS radius of the source points about their centroid (1 for a single point).
    """

    centers: np.ndarray
    weights: np.ndarray
    linear: np.ndarray
    translation: np.ndarray
    shift: np.ndarray
    scale: float

    @property
    def dim(self) -> int:
        """Dimension n of the space."""
        return self.centers.shape[1]

    def __call__(self, points) -> np.ndarray:
        """Evaluate f at `points` : (k, n) array; returns (k, n)."""
        return self._values(as_points(points, "points", dim=self.dim), "points")

    def _values(self, points: np.ndarray, name: str) -> np.ndarray:
        """f at checked `points`; ValueError naming `name` where it cannot be computed."""
        u = self._normalised(points, name)
        sigma = kernel(distances(u, self.centers), self.dim)
        values = self.shift + self.scale * (
            u @ self.linear + self.translation + sigma @ self.weights
        )
        return self._finite(values, u, name)

    def jacobian(self, points) -> np.ndarray:
        """Jacobian of f at `points` : (k, n) array; (k, n, n) with J[k, a, b] = df_a / dx_b."""
        return self._jacobians(as_points(points, "points", dim=self.dim), "points")

    def _jacobians(self, points: np.ndarray, name: str) -> np.ndarray:
        """Jacobians at checked `points`; ValueError naming `name` where they cannot be computed."""
        u = self._normalised(points, name)
        offsets = u[:, None, :] - self.centers[None, :, :]  # (k, N, n)
        factor = _kernel_gradient_factor(np.linalg.norm(offsets, axis=2), self.dim)  # (k, N)
        # dg_a/du_b = A[b, a] + sum_i w_ia g(r_i) (u - c_i)_b; df/dx = dg/du.
        kernel_part = np.einsum("kn,na,knb->kab", factor, self.weights, offsets)
        return self._finite(self.linear.T[None, :, :] + kernel_part, u, name)

    def _normalised(self, points: np.ndarray, name: str) -> np.ndarray:
        """(points - shift) / scale, the kernel's coordinates, whose distances it squares: they
        must obey the same bound as the caller's coordinates (MAX_MAGNITUDE)."""
        u = (points - self.shift) / self.scale
        if u.size and not np.abs(u).max() <= MAX_MAGNITUDE:
            raise ValueError(
                f"Expected `{name}` within {MAX_MAGNITUDE:g} source radii ({self.scale:.3g}) of "
                f"the spline's centroid, got {np.abs(u).max():.3g} radii: the kernel overflows."
            )
        return u

    def _finite(self, values: np.ndarray, u: np.ndarray, name: str) -> np.ndarray:
        """`values` at normalised points `u`, or ValueError naming `name` if any overflowed."""
        if not np.all(np.isfinite(values)):
            raise ValueError(
                f"Expected `{name}` near enough the spline's centres to evaluate finitely: they "
                f"lie up to {np.abs(u).max():.3g} source radii ({self.scale:.3g}) from its "
                "centroid, where its values overflow."
            )
        return values

    @property
    def bending_energy(self) -> float:
        """tr(W^T K W) of f in the caller's units: proportional to the integral of Eq. (3)."""
        gram = kernel(distances(self.centers, self.centers), self.dim)
        energy = float(np.einsum("ia,ij,ja->", self.weights, gram, self.weights))
        # Under x = shift + scale * u, the 2D energy is scale-free and the 3D one scales with it.
        return max(energy, 0.0) * self.scale ** (2 - _kernel_power(self.dim))

    @classmethod
    def identity(cls, dim: int) -> TPS:
        """The identity map of R^dim (no kernel centres), dim = 2 or 3."""
        if (
            isinstance(dim, bool)
            or not isinstance(dim, int | np.integer)
            or dim not in SUPPORTED_DIMS
        ):
            raise ValueError(f"Expected `dim` in {SUPPORTED_DIMS}, got {dim!r}.")
        return cls(
            centers=np.zeros((0, dim)),
            weights=np.zeros((0, dim)),
            linear=np.eye(dim),
            translation=np.zeros(dim),
            shift=np.zeros(dim),
            scale=1.0,
        )


@dataclass(frozen=True)
class _Normalisation:
    """Shift and scale taking the source points to unit RMS radius about the origin."""

    shift: np.ndarray
    scale: float

    @classmethod
    def of(cls, points: np.ndarray) -> _Normalisation:
        radius = rms_radius(points)
        return cls(shift=points.mean(axis=0), scale=radius if radius > 0 else 1.0)


def rms_radius(points: np.ndarray) -> float:
    """RMS distance of `points` (N, n) from their centroid."""
    shift = points.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum((points - shift) ** 2, axis=1))))


@dataclass(frozen=True)
class TPSBasis:
    """What a fit needs that depends on the source points only; reuse it across many fits.

    The constrained weights are W = Q2 gamma with the columns of Q2 spanning the null space of
    [1 U]^T, and the bending energy of such W is |L^T gamma|^2 with L L^T = Q2^T K Q2.
    """

    source: np.ndarray  # (N, n) in the caller's units
    normalisation: _Normalisation
    affine_block: np.ndarray  # (N, n + 1): [1 U]
    kernel_matrix: np.ndarray  # (N, N): K
    null_space: np.ndarray  # (N, N - rank): Q2
    bending_root: np.ndarray  # (N - rank, N - rank): L^T
    design: np.ndarray  # (N, N - rank + n + 1): [K Q2, 1, U], the data rows of every fit

    @classmethod
    def of(cls, source: np.ndarray) -> TPSBasis:
        normalisation = _Normalisation.of(source)
        u = (source - normalisation.shift) / normalisation.scale
        dim = source.shape[1]
        affine_block = np.hstack([np.ones((len(u), 1)), u])
        left, singular, _ = np.linalg.svd(affine_block, full_matrices=True)
        rank = int(np.sum(singular > _RANK_TOLERANCE * singular[0]))
        null_space = left[:, rank:]
        kernel_matrix = kernel(distances(u, u), dim)
        projected = null_space.T @ kernel_matrix @ null_space
        values, vectors = np.linalg.eigh((projected + projected.T) / 2)
        bending_root = (vectors * np.sqrt(np.clip(values, 0.0, None))).T
        design = np.hstack([kernel_matrix @ null_space, affine_block])
        return cls(
            source, normalisation, affine_block, kernel_matrix, null_space, bending_root, design
        )

    def fit(
        self,
        targets: np.ndarray,
        regularization: float,
        weights: np.ndarray | None = None,
        affine_regularization: float = 0.0,
        affine_target: np.ndarray | None = None,
    ) -> TPS:
        """Fit with inputs already checked; see `fit_tps` for the meaning of each.

        `affine_target` (n, n), default the identity, is what `affine_regularization` pulls the
        linear part towards.
        """
        n_points, dim = self.source.shape
        norm = self.normalisation
        # Eq. (6) in normalised units: the data term scales with scale^2, the kernel with
        # scale^power, so lambda and the affine weight are rescaled to keep the same minimiser.
        lam = regularization / norm.scale ** _kernel_power(dim)
        alpha = affine_regularization / norm.scale**2
        v = (targets - norm.shift) / norm.scale
        sqrt_w = np.sqrt(np.ones(n_points) if weights is None else weights)

        # Unknowns [gamma; delta], with W = Q2 gamma and [t; A] = [0; I] + delta, so that a
        # minimum-norm solution keeps undetermined affine directions at the identity.
        n_gamma = self.null_space.shape[1]
        bending = lam > 0 and n_gamma > 0
        n_rows = n_points + (n_gamma if bending else 0) + (dim if alpha > 0 else 0)
        design = np.zeros((n_rows, n_gamma + dim + 1))
        rhs = np.zeros((n_rows, dim))
        reference = np.vstack([np.zeros((1, dim)), np.eye(dim)])
        design[:n_points] = sqrt_w[:, None] * self.design
        rhs[:n_points] = sqrt_w[:, None] * (v - self.affine_block @ reference)
        if bending:
            design[n_points : n_points + n_gamma, :n_gamma] = np.sqrt(lam) * self.bending_root
        if alpha > 0:
            design[n_rows - dim :, n_gamma + 1 :] = np.sqrt(alpha) * np.eye(dim)
            pull = np.zeros((dim, dim)) if affine_target is None else affine_target - np.eye(dim)
            rhs[n_rows - dim :] = np.sqrt(alpha) * pull
        # scipy.linalg is imported here, not with the module: it costs about 0.4 s, and the
        # compiled annealing never needs it.
        from scipy.linalg import lstsq

        solution = lstsq(
            design, rhs, cond=_RANK_TOLERANCE, lapack_driver="gelsy", check_finite=False
        )[0]
        affine = reference + solution[n_gamma:]
        return TPS(
            centers=(self.source - norm.shift) / norm.scale,
            weights=self.null_space @ solution[:n_gamma],
            linear=affine[1:],
            translation=affine[0],
            shift=norm.shift,
            scale=norm.scale,
        )

    def at_source(self, transform: TPS) -> np.ndarray:
        """f(source) for a `transform` returned by `fit` (its kernel values are K)."""
        norm = self.normalisation
        u = (self.source - norm.shift) / norm.scale
        warped = (
            u @ transform.linear + transform.translation + self.kernel_matrix @ transform.weights
        )
        return norm.shift + norm.scale * warped


def fit_tps(
    source,
    targets,
    regularization: float = 0.0,
    weights=None,
    affine_regularization: float = 0.0,
) -> TPS:
    """Fit a thin plate spline taking `source` towards `targets` (Eq. 6-7).

    Minimises  sum_i w_i |targets_i - f(source_i)|^2 + regularization * tr(W^T K W)
                                                     + affine_regularization * |A - I|_F^2.

    Parameters
    ----------
    source : (N, n) array
        Kernel centres, n = 2 or 3; at least one point.
    targets : (N, n) array
        Where each source point should go.
    regularization : float
        lambda >= 0, the weight of the bending energy. 0 interpolates (for well-spread points).
    weights : (N,) array, optional
        Non-negative weight of each point's residual (default 1).
    affine_regularization : float
        >= 0, pull of the linear part A towards the identity. The default 0 reproduces affine
        maps exactly for any `regularization`.

    Every coordinate is at most 1e150 in magnitude, the source's RMS radius 0 or at least
    1e-150, and the weights, finite, divided by its power (radius^2 in 2D, radius in 3D;
    radius^2 for `affine_regularization`) at most 1e300; else ValueError naming the argument.

    Returns
    -------
    TPS
        The fitted spline. Degenerate sources (collinear, coplanar in 3D, duplicate points) give
        the minimiser whose affine part is closest to the identity; see the module docstring.
    """
    source = as_points(source, "source")
    targets = as_points(targets, "targets", dim=source.shape[1])
    if targets.shape[0] != source.shape[0]:
        raise ValueError(
            f"Expected `targets` to have shape {source.shape} like `source`, got {targets.shape}."
        )
    if weights is not None:
        weights = as_array(weights, "weights", (source.shape[0],))
        if np.any(weights < 0):
            raise ValueError("Expected `weights` to be non-negative.")
    # The weights' bound is relative to the source's size (check_fit_scales): lambda is in
    # length^2 in 2D, so clouds in large units take large weights.
    regularization = as_scalar(regularization, "regularization", minimum=0.0, maximum=math.inf)
    affine_regularization = as_scalar(
        affine_regularization, "affine_regularization", minimum=0.0, maximum=math.inf
    )
    check_fit_scales(
        rms_radius(source),
        source.shape[1],
        "source",
        ("`regularization`", regularization),
        ("`affine_regularization`", affine_regularization),
    )
    basis = TPSBasis.of(source)
    transform = basis.fit(targets, regularization, weights, affine_regularization)
    if first_non_finite(transform) is not None:
        norm = basis.normalisation
        raise ValueError(
            "Expected `source`, `targets` and `regularization` at scales that fit finitely: "
            f"the source's RMS radius is {norm.scale:.3g}, the targets lie up to "
            f"{np.abs(targets - norm.shift).max() / norm.scale:.3g} radii from its centroid and "
            f"lambda is {regularization:.3g}, and the fit overflows. Express the data in other "
            "units."
        )
    return transform
