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

from dataclasses import dataclass

import numpy as np

from tsmrpm._distances import distances
from tsmrpm._validation import as_array, as_points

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


@dataclass(frozen=True)
class TPS:
    """A fitted thin plate spline x -> f(x) in R^n. Build it with :func:`fit_tps`.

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
        points = as_points(points, "points", dim=self.dim)
        u = (points - self.shift) / self.scale
        sigma = kernel(distances(u, self.centers), self.dim)
        return self.shift + self.scale * (u @ self.linear + self.translation + sigma @ self.weights)

    def jacobian(self, points) -> np.ndarray:
        """Jacobian of f at `points` : (k, n) array; (k, n, n) with J[k, a, b] = df_a / dx_b."""
        points = as_points(points, "points", dim=self.dim)
        u = (points - self.shift) / self.scale
        offsets = u[:, None, :] - self.centers[None, :, :]  # (k, N, n)
        factor = _kernel_gradient_factor(np.linalg.norm(offsets, axis=2), self.dim)  # (k, N)
        # dg_a/du_b = A[b, a] + sum_i w_ia g(r_i) (u - c_i)_b; df/dx = dg/du.
        kernel_part = np.einsum("kn,na,knb->kab", factor, self.weights, offsets)
        return self.linear.T[None, :, :] + kernel_part

    @property
    def bending_energy(self) -> float:
        """tr(W^T K W) of f in the caller's units: proportional to the integral of Eq. (3)."""
        gram = kernel(distances(self.centers, self.centers), self.dim)
        energy = float(np.einsum("ia,ij,ja->", self.weights, gram, self.weights))
        # Under x = shift + scale * u, the 2D energy is scale-free and the 3D one scales with it.
        return max(energy, 0.0) * self.scale ** (2 - _kernel_power(self.dim))

    @classmethod
    def identity(cls, dim: int) -> TPS:
        """The identity map of R^dim (no kernel centres)."""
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
        shift = points.mean(axis=0)
        radius = float(np.sqrt(np.mean(np.sum((points - shift) ** 2, axis=1))))
        return cls(shift=shift, scale=radius if radius > 0 else 1.0)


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
        """Fit with inputs already checked; see :func:`fit_tps` for the meaning of each.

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
        """f(source) for a `transform` returned by :meth:`fit` (its kernel values are K)."""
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
    _check_non_negative(regularization, "regularization")
    _check_non_negative(affine_regularization, "affine_regularization")
    return TPSBasis.of(source).fit(targets, regularization, weights, affine_regularization)


def _check_non_negative(value: float, name: str) -> None:
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"Expected `{name}` to be a finite number >= 0, got {value!r}.")
