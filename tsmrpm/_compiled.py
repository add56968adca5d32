"""Compiled annealing of TPS-RPM: the reference loop of `tsmrpm.rpm`, in numba.

The same algorithm step by step (Eq. 2, 4, 6, 7 with the same Sinkhorn stopping rule, the same
rigid starts and the same pull of the affine part), written as loops over small arrays so that
one registration makes a handful of Python calls instead of about 90,000. Only the solve of
Eq. (6) is done differently: the reference calls a rank-revealing QR least-squares solver,
this module solves the normal equations by Cholesky with one step of refinement on the
unsquared residual, and falls back to SciPy's SVD least-squares solver (the same minimiser)
when the system is rank deficient or badly conditioned. Results agree with the reference to
rounding (about 1e-13 on the grid ropes).

Importing this module imports numba (about 0.3 s). The kernels are compiled on their first use
on a machine (16-18 s here, once) and cached on disk (``cache=True``): later processes load
them in under a second. To keep that first compile short the kernels are plain loops: no
array expressions (each compiles numba's shape checks and their error messages), no numba
linear algebra (its LAPACK bindings took 20 of the 45 s this once cost). The BLAS and LAPACK
calls left, the bending matrix once per call (`bending_matrix`), the normal matrix from 48
unknowns on and the rank-deficient fallback, are SciPy's, the library numba's own bindings
call, made outside the compiled code (``objmode`` inside it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, objmode
from scipy.linalg import blas as _blas
from scipy.linalg import lstsq as _scipy_lstsq

_LOG_FLOOR = -700.0
_TINY = 1e-300
# A Cholesky pivot below this fraction of the largest means the normal equations are too badly
# conditioned (cond(G) > 1e12, cond of the least-squares system > 1e6) to trust: solve by SVD.
_PIVOT_RATIO = 1e-12
_RANK_TOLERANCE = 1e-10
# From this many unknowns on, the normal matrix is formed by BLAS (O(N^3), where BLAS wins);
# below, the call costs more than the loops.
_BLAS_SIZE = 48
# Up to this many unknowns, each design row's outer product is kept (N p^2 numbers) and the
# normal matrix is their weighted sum: one long vectorised loop instead of p^2 short sums.
_PRODUCTS_SIZE = 32


# The solve's sums may be reassociated (vectorised, summed in another order: rounding only);
# nothing is assumed about NaN or infinity.
_REASSOCIATE = {"reassoc", "contract"}


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _dot(a, b):
    total = 0.0
    for k in range(a.shape[0]):
        total += a[k] * b[k]
    return total


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _weighted_dot(a, weights, b):
    total = 0.0
    for k in range(a.shape[0]):
        total += a[k] * weights[k] * b[k]
    return total


# exp(x) for _LOG_FLOOR < x <= 0 as 2^k exp(r), |r| <= ln(2) / 2, exp(r) by its Taylor series
# to degree 13 (truncation below 1e-17 relative): within an ulp of the C library's exp, and a
# loop of it vectorises.
_LN2_HIGH = 6.93147180369123816490e-01
_LN2_LOW = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_POWERS_OF_HALF = np.array([2.0**-k for k in range(1075)])
_TAYLOR = np.array([1.0 / math.factorial(k) for k in range(13, -1, -1)])


@njit(cache=True, nogil=True, fastmath={"contract"})
def _exp(x):
    k = np.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HIGH) - k * _LN2_LOW
    value = _TAYLOR[0]
    for coefficient in _TAYLOR[1:]:
        value = value * r + coefficient
    return value * _POWERS_OF_HALF[int(-k)]


@njit(cache=True, nogil=True)
def _kernel(warped, y, temperature, outlier_distance, pairs, kernel):
    """Eq. (4) with the outlier row and column, in `kernel` (N + 1, N' + 1); see rpm.py."""
    n, m, dim = warped.shape[0], y.shape[0], y.shape[1]
    log_k = kernel  # filled with the logarithm first, exponentiated in place
    outlier = -(outlier_distance**2) / (2.0 * temperature)
    for i in range(n):
        for j in range(m):
            total = 0.0
            for a in range(dim):
                diff = warped[i, a] - y[j, a]
                total += diff * diff
            log_k[i, j] = -total / (2.0 * temperature)
        log_k[i, m] = outlier
    for j in range(m + 1):
        log_k[n, j] = outlier
    for i in range(n):
        top = log_k[i, 0]
        for j in range(1, m + 1):
            if log_k[i, j] > top:
                top = log_k[i, j]
        for j in range(m + 1):
            log_k[i, j] -= top
    column_top = log_k[0, :m].copy()  # row by row, so that the loops run along memory
    for i in range(1, n + 1):
        for j in range(m):
            column_top[j] = max(column_top[j], log_k[i, j])
    for i in range(n + 1):
        for j in range(m):
            log_k[i, j] -= column_top[j]
        for j in range(m + 1):
            value = log_k[i, j]
            kernel[i, j] = _exp(value) if value > _LOG_FLOOR else 0.0
    kernel[n, m] = 0.0
    for k in range(pairs.shape[0]):
        for j in range(m + 1):
            kernel[pairs[k, 0], j] = 0.0
        for i in range(n + 1):
            kernel[i, pairs[k, 1]] = 0.0
    for k in range(pairs.shape[0]):
        kernel[pairs[k, 0], pairs[k, 1]] = 1.0


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _sinkhorn(kernel, transposed, iterations, tol, capacity, rows, columns, mass_rows):
    """Alternating normalisation of the inlier rows and columns (the reference's loop and
    stopping rule); the scalings in `rows` (N + 1,) and `columns` (N' + 1,), whose outlier
    entries stay 1. `transposed` is `kernel` transposed, so that every sum runs over
    contiguous memory."""
    n, m = kernel.shape[0] - 1, kernel.shape[1] - 1
    for i in range(n + 1):
        rows[i] = 1.0
    for j in range(m + 1):
        columns[j] = 1.0
    for _ in range(iterations):
        worst = 0.0
        for i in range(n):
            mass = _dot(kernel[i], columns)
            mass_rows[i] = mass
            worst = max(worst, abs(rows[i] * mass - 1.0))
        if worst < tol:
            break
        for i in range(n):
            rows[i] = 1.0 / max(mass_rows[i], _TINY)
        for j in range(m):
            columns[j] = capacity[j] / max(_dot(transposed[j], rows), _TINY)


@njit(cache=True, nogil=True)
def _nearest_rotation(matrix):
    """The rotation nearest `matrix` (d, d) in the Frobenius norm; d = 2 or 3."""
    out = np.empty(matrix.shape)
    if matrix.shape[0] == 2:
        angle = np.arctan2(matrix[1, 0] - matrix[0, 1], matrix[0, 0] + matrix[1, 1])
        c, s = np.cos(angle), np.sin(angle)
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = c, -s, s, c
        return out
    # Horn (1987): the unit quaternion maximising trace(R^T matrix) is the eigenvector of the
    # largest eigenvalue of this symmetric 4 x 4 matrix.
    m = matrix
    k = np.empty((4, 4))
    k[0, 0] = m[0, 0] + m[1, 1] + m[2, 2]
    k[1, 1] = m[0, 0] - m[1, 1] - m[2, 2]
    k[2, 2] = -m[0, 0] + m[1, 1] - m[2, 2]
    k[3, 3] = -m[0, 0] - m[1, 1] + m[2, 2]
    k[0, 1] = k[1, 0] = m[2, 1] - m[1, 2]
    k[0, 2] = k[2, 0] = m[0, 2] - m[2, 0]
    k[0, 3] = k[3, 0] = m[1, 0] - m[0, 1]
    k[1, 2] = k[2, 1] = m[0, 1] + m[1, 0]
    k[1, 3] = k[3, 1] = m[0, 2] + m[2, 0]
    k[2, 3] = k[3, 2] = m[1, 2] + m[2, 1]
    vectors = _jacobi_eigenvectors(k)
    best = 0
    for i in range(1, 4):
        if k[i, i] > k[best, best]:
            best = i
    w, x, y, z = vectors[0, best], vectors[1, best], vectors[2, best], vectors[3, best]
    out[0, 0] = w * w + x * x - y * y - z * z
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = w * w - x * x + y * y - z * z
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = w * w - x * x - y * y + z * z
    return out


@njit(cache=True, nogil=True)
def _jacobi_eigenvectors(a):
    """Cyclic Jacobi rotations of the symmetric `a` in place, to its eigenvalues on the
    diagonal; returns the eigenvectors as columns (Golub and Van Loan, Alg. 8.5.3)."""
    size = a.shape[0]
    vectors = np.zeros((size, size))
    for i in range(size):
        vectors[i, i] = 1.0
    for _ in range(50):
        off = 0.0
        scale = 0.0
        for p in range(size):
            scale += a[p, p] * a[p, p]
            for q in range(p + 1, size):
                off += a[p, q] * a[p, q]
        if off <= 1e-32 * scale or off == 0.0:
            break
        for p in range(size - 1):
            for q in range(p + 1, size):
                if a[p, q] == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for r in range(size):
                    arp, arq = a[r, p], a[r, q]
                    a[r, p] = c * arp - s * arq
                    a[r, q] = s * arp + c * arq
                for r in range(size):
                    apr, aqr = a[p, r], a[q, r]
                    a[p, r] = c * apr - s * aqr
                    a[q, r] = s * apr + c * aqr
                for r in range(size):
                    vrp, vrq = vectors[r, p], vectors[r, q]
                    vectors[r, p] = c * vrp - s * vrq
                    vectors[r, q] = s * vrp + c * vrq
    return vectors


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _cholesky(gram, lower, upper):
    """lower @ lower.T = gram (and upper = lower.T); False if a pivot is not safely positive."""
    p = gram.shape[0]
    largest = 0.0
    for k in range(p):
        largest = max(largest, gram[k, k])
    for k in range(p):
        pivot = gram[k, k] - _dot(lower[k, :k], lower[k, :k])
        if not pivot > _PIVOT_RATIO * largest:
            return False
        pivot = np.sqrt(pivot)
        lower[k, k] = pivot
        upper[k, k] = pivot
        for i in range(k + 1, p):
            value = (gram[i, k] - _dot(lower[i, :k], lower[k, :k])) / pivot
            lower[i, k] = value
            upper[k, i] = value
    return True


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _cholesky_solve(lower, upper, rhs):
    """Solve lower @ upper @ x = rhs in place, one right-hand side per row of rhs (d, p)."""
    d, p = rhs.shape
    for c in range(d):
        x = rhs[c]
        for i in range(p):
            x[i] = (x[i] - _dot(lower[i, :i], x[:i])) / lower[i, i]
        for i in range(p - 1, -1, -1):
            x[i] = (x[i] - _dot(upper[i, i + 1 :], x[i + 1 :])) / upper[i, i]


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _normal_residual(design, design_t, weights, data, bending, lam, alpha, pull, solution):
    """Minus the gradient of Eq. (6)'s objective at `solution` (d, p), from the unsquared
    data residual; the same layout as `solution`."""
    n_points = design.shape[0]
    dim, p = solution.shape
    n_gamma = bending.shape[0]
    residual = np.empty((dim, n_points))
    out = np.empty((dim, p))
    for c in range(dim):
        for i in range(n_points):
            residual[c, i] = data[c, i] - _dot(design[i], solution[c])
        for a in range(p):
            out[c, a] = _weighted_dot(design_t[a], weights, residual[c])
        if lam > 0:
            for a in range(n_gamma):
                out[c, a] -= lam * _dot(bending[a], solution[c, :n_gamma])
        if alpha > 0:
            for a in range(dim):
                out[c, n_gamma + 1 + a] += alpha * (pull[a, c] - solution[c, n_gamma + 1 + a])
    return out


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _fit(design, design_t, products, bending, bending_root, weights, data, lam, alpha, pull):
    """Unknowns [gamma; delta] of Eq. (6) (see TPSBasis.fit), one row per coordinate (d, p).

    `data` (d, N) is the normalised target minus the source, the right-hand side of the data
    rows before weighting. `products` (N, p * p) holds each design row's outer product with
    itself, or has no rows (then the normal matrix is summed another way).
    """
    n_points, p = design.shape
    dim = data.shape[0]
    n_gamma = bending.shape[0]
    if products.shape[0] > 0:
        gram = np.zeros((p, p))
        if lam > 0:
            _add_scaled(gram, lam, bending)
        flat = gram.reshape(p * p)
        for i in range(n_points):
            w = weights[i]
            row = products[i]
            for k in range(p * p):
                flat[k] += w * row[k]
    elif p >= _BLAS_SIZE:
        gram = _blas_gram(design_t, design, weights)
        if lam > 0:
            _add_scaled(gram, lam, bending)
    else:
        gram = np.empty((p, p))
        for a in range(p):
            for b in range(a, p):
                value = _weighted_dot(design_t[a], weights, design_t[b])
                if lam > 0 and b < n_gamma:
                    value += lam * bending[a, b]
                gram[a, b] = value
                gram[b, a] = value
    rhs = np.empty((dim, p))
    for c in range(dim):
        for a in range(p):
            rhs[c, a] = _weighted_dot(design_t[a], weights, data[c])
    if alpha > 0:
        for a in range(dim):
            gram[n_gamma + 1 + a, n_gamma + 1 + a] += alpha
            for c in range(dim):
                rhs[c, n_gamma + 1 + a] += alpha * pull[a, c]
    lower = np.zeros((p, p))
    upper = np.zeros((p, p))
    if _cholesky(gram, lower, upper):
        _cholesky_solve(lower, upper, rhs)
        correction = _normal_residual(
            design, design_t, weights, data, bending, lam, alpha, pull, rhs
        )
        _cholesky_solve(lower, upper, correction)
        for c in range(dim):
            for a in range(p):
                rhs[c, a] += correction[c, a]
        return rhs
    # Rank deficient (a straight rope with a free affine part): the minimum-norm minimiser of
    # the stacked system, as the reference's rank-revealing solve returns.
    bend_rows = n_gamma if (lam > 0 and n_gamma > 0) else 0
    alpha_rows = dim if alpha > 0 else 0
    stacked = np.zeros((n_points + bend_rows + alpha_rows, p))
    target = np.zeros((n_points + bend_rows + alpha_rows, dim))
    for i in range(n_points):
        root = np.sqrt(weights[i])
        for a in range(p):
            stacked[i, a] = root * design[i, a]
        for c in range(dim):
            target[i, c] = root * data[c, i]
    if bend_rows:
        root = np.sqrt(lam)
        for a in range(n_gamma):
            for b in range(n_gamma):
                stacked[n_points + a, b] = root * bending_root[a, b]
    if alpha_rows:
        root = np.sqrt(alpha)
        for a in range(dim):
            stacked[n_points + bend_rows + a, n_gamma + 1 + a] = root
            for c in range(dim):
                target[n_points + bend_rows + a, c] = root * pull[a, c]
    return _lstsq(stacked, target)


@njit(cache=True, nogil=True)
def _add_scaled(gram, lam, bending):
    """gram[:n, :n] += lam * bending, bending (n, n)."""
    for a in range(bending.shape[0]):
        for b in range(bending.shape[1]):
            gram[a, b] += lam * bending[a, b]


# Each object-mode block is a function of its own: numba mis-compiles one inside a branch.
@njit(cache=True)
def _blas_gram(design_t, design, weights):
    with objmode(gram="float64[:, ::1]"):
        gram = _weighted_gram(design_t, design, weights)
    return gram


@njit(cache=True)
def _lstsq(stacked, target):
    with objmode(solution="float64[:, ::1]"):
        solution = _minimum_norm(stacked, target)
    return solution


def _weighted_gram(design_t, design, weights):
    """design_t @ (design * weights[:, None]) by BLAS's dgemm, called as numba's matrix
    product calls it (C^T = B^T A^T in column-major order): the same numbers."""
    return np.ascontiguousarray(_blas.dgemm(1.0, (design * weights[:, None]).T, design_t.T).T)


def _minimum_norm(stacked, target):
    """The minimum-norm least-squares solution (d, p) of stacked @ X = target by SVD."""
    return np.ascontiguousarray(
        _scipy_lstsq(stacked, target, cond=_RANK_TOLERANCE, lapack_driver="gelsd")[0].T
    )


@njit(cache=True, nogil=True)
def _soft_targets(kernel, rows, columns, y_t, warped, data, mass, basis_shift, basis_scale, u):
    """Targets of Eq. (6) (rows normalised by their inlier mass; a row with almost no inlier
    mass keeps its point) as the fit's `data` (d, N), and that mass in `mass` (N,); `y_t` is the
    target transposed (d, N')."""
    n, m, dim = warped.shape[0], y_t.shape[1], y_t.shape[0]
    entries = np.empty(m)
    for i in range(n):
        total = 0.0
        for j in range(m):
            entries[j] = rows[i] * kernel[i, j] * columns[j]
            total += entries[j]
        mass[i] = total
        for a in range(dim):
            weighted = 0.0
            for j in range(m):
                weighted += entries[j] * y_t[a, j]
            target = weighted / total if total > 1e-12 else warped[i, a]
            data[a, i] = (target - basis_shift[a]) / basis_scale - u[i, a]


@njit(cache=True, nogil=True, fastmath=_REASSOCIATE)
def _warp(solution, n_gamma, null_space, kernel_matrix, u, basis_shift, basis_scale, warped):
    """The fitted TPS at the source, in `warped` (N, d); returns its kernel weights (d, N)."""
    n, dim = u.shape
    weights = np.empty((dim, n))
    for c in range(dim):
        gamma = solution[c, :n_gamma]
        for i in range(n):
            weights[c, i] = _dot(null_space[i], gamma)
    for i in range(n):
        for c in range(dim):
            linear = u[i, c]  # the identity's share of A = I + delta_A
            for a in range(dim):
                linear += u[i, a] * solution[c, n_gamma + 1 + a]
            bent = _dot(kernel_matrix[i], weights[c])
            warped[i, c] = basis_shift[c] + basis_scale * ((linear + solution[c, n_gamma]) + bent)
    return weights


@njit(cache=True, nogil=True)
def anneal(
    x,
    y,
    linears,
    translations,
    warped_in,
    weights_in,
    first_step,
    stop_step,
    temperatures,
    lambdas,
    inner_iterations,
    outlier_distance,
    sinkhorn_iterations,
    sinkhorn_tol,
    capacity,
    affine_regularization,
    pairs,
    basis_shift,
    basis_scale,
    power,
    u,
    kernel_matrix,
    null_space,
    bending_root,
    bending,
    design,
):
    """Anneal every start through steps first_step .. stop_step - 1 of the schedule.

    Each start's state on entry is its linear part `linears` (S, d, d), translation (S, d),
    warped source `warped_in` (S, N, d) and kernel weights `weights_in` (S, N, d); at
    first_step 0 the warped source is computed from the rigid start instead. Returns the state
    after the last step (kernel weights, linear parts, translations, in the basis' normalised
    units, and the warped source) and the correspondence (S, N + 1, N' + 1) at the temperature
    of step stop_step (the last step's where stop_step is the schedule's end): the one step
    stop_step starts from. A run split at any step gives the same numbers as one run."""
    starts, n, dim = linears.shape[0], x.shape[0], x.shape[1]
    m = y.shape[0]
    n_gamma = null_space.shape[1]
    design_t = _transposed(design)
    y_t = _transposed(y)
    p = design.shape[1]
    products = np.empty((n if p <= _PRODUCTS_SIZE else 0, p * p))
    for i in range(products.shape[0]):
        for a in range(p):
            for b in range(p):
                products[i, a * p + b] = design[i, a] * design[i, b]
    out_weights = np.zeros((starts, n, dim))
    out_linear = np.empty((starts, dim, dim))
    out_translation = np.empty((starts, dim))
    out_warped = np.empty((starts, n, dim))
    out_match = np.empty((starts, n + 1, m + 1))
    kernel = np.empty((n + 1, m + 1))
    transposed = np.empty((m + 1, n + 1))
    rows, columns = np.empty(n + 1), np.empty(m + 1)
    mass_rows = np.empty(n)
    data = np.empty((dim, n))
    mass = np.empty(n)
    n_steps = temperatures.shape[0]
    for start in range(starts):
        linear = linears[start].copy()
        translation = translations[start].copy()
        warped = warped_in[start].copy()
        if first_step == 0:
            for i in range(n):
                for c in range(dim):
                    value = 0.0
                    for a in range(dim):
                        value += x[i, a] * linear[a, c]
                    warped[i, c] = value + translation[c]
        kernel_weights = np.empty((dim, n))
        for i in range(n):
            for c in range(dim):
                kernel_weights[c, i] = weights_in[start, i, c]
        for step in range(first_step, stop_step + 1):
            last = step == stop_step
            temperature = temperatures[min(step, n_steps - 1)]
            for _ in range(1 if last else inner_iterations):
                _kernel(warped, y, temperature, outlier_distance, pairs, kernel)
                for i in range(n + 1):
                    for j in range(m + 1):
                        transposed[j, i] = kernel[i, j]
                _sinkhorn(
                    kernel,
                    transposed,
                    sinkhorn_iterations,
                    sinkhorn_tol,
                    capacity,
                    rows,
                    columns,
                    mass_rows,
                )
                if last:
                    for i in range(n + 1):
                        for j in range(m + 1):
                            out_match[start, i, j] = rows[i] * kernel[i, j] * columns[j]
                    break
                _soft_targets(
                    kernel, rows, columns, y_t, warped, data, mass, basis_shift, basis_scale, u
                )
                lam = lambdas[step]
                pull = _nearest_rotation(linear)
                for a in range(dim):
                    pull[a, a] -= 1.0
                solution = _fit(
                    design,
                    design_t,
                    products,
                    bending,
                    bending_root,
                    mass,
                    data,
                    lam / basis_scale**power,
                    affine_regularization * lam / basis_scale**2,
                    pull,
                )
                kernel_weights = _warp(
                    solution,
                    n_gamma,
                    null_space,
                    kernel_matrix,
                    u,
                    basis_shift,
                    basis_scale,
                    warped,
                )
                for a in range(dim):
                    translation[a] = solution[a, n_gamma]
                    for c in range(dim):
                        linear[a, c] = (1.0 if a == c else 0.0) + solution[c, n_gamma + 1 + a]
        for a in range(dim):
            out_translation[start, a] = translation[a]
            for c in range(dim):
                out_linear[start, a, c] = linear[a, c]
        for i in range(n):
            for c in range(dim):
                out_weights[start, i, c] = kernel_weights[c, i]
                out_warped[start, i, c] = warped[i, c]
    return out_weights, out_linear, out_translation, out_warped, out_match


@njit(cache=True, nogil=True)
def _transposed(a):
    out = np.empty((a.shape[1], a.shape[0]))
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[j, i] = a[i, j]
    return out


def bending_matrix(bending_root: np.ndarray) -> np.ndarray:
    """bending_root.T @ bending_root by BLAS, called as numba's matrix product calls it."""
    return np.ascontiguousarray(_blas.dgemm(1.0, bending_root.T, bending_root.T, trans_b=1).T)
