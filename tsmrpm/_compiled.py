"""Compiled annealing of TPS-RPM: the reference loop of :mod:`tsmrpm.rpm`, in numba.

The same algorithm step by step (Eq. 2, 4, 6, 7 with the same Sinkhorn stopping rule, the same
rigid starts and the same pull of the affine part), written as loops over small arrays so that
one registration makes a handful of Python calls instead of about 90,000. Only the solve of
Eq. (6) is done differently: the reference calls a rank-revealing QR least-squares solver,
this module solves the normal equations by Cholesky with one step of refinement on the
unsquared residual, and falls back to numba's SVD least-squares solver (the same minimiser)
when the system is rank deficient or badly conditioned. Results agree with the reference to
rounding (about 1e-13 on the grid ropes).

Importing this module imports numba (about 0.3 s); the kernels are compiled on first use and
cached on disk (``cache=True``), so later processes load them in a fraction of a second.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_LOG_FLOOR = -700.0
_TINY = 1e-300
# A Cholesky pivot below this fraction of the largest means the normal equations are too badly
# conditioned (cond(G) > 1e12, cond of the least-squares system > 1e6) to trust: solve by SVD.
_PIVOT_RATIO = 1e-12
_RANK_TOLERANCE = 1e-10


@njit(cache=True)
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
    for j in range(m):
        top = log_k[0, j]
        for i in range(1, n + 1):
            if log_k[i, j] > top:
                top = log_k[i, j]
        for i in range(n + 1):
            log_k[i, j] -= top
    for i in range(n + 1):
        for j in range(m + 1):
            value = log_k[i, j]
            kernel[i, j] = np.exp(value) if value > _LOG_FLOOR else 0.0
    kernel[n, m] = 0.0
    for k in range(pairs.shape[0]):
        for j in range(m + 1):
            kernel[pairs[k, 0], j] = 0.0
        for i in range(n + 1):
            kernel[i, pairs[k, 1]] = 0.0
    for k in range(pairs.shape[0]):
        kernel[pairs[k, 0], pairs[k, 1]] = 1.0


@njit(cache=True)
def _sinkhorn(kernel, transposed, iterations, tol, rows, columns, mass_rows, mass_columns):
    """Alternating normalisation of the inlier rows and columns; scalings in `rows`, `columns`.

    Loops run over the contiguous index innermost so that each sum keeps its order and still
    vectorises.
    """
    n, m = kernel.shape[0] - 1, kernel.shape[1] - 1
    rows[:] = 1.0
    columns[:] = 1.0
    for _ in range(iterations):
        mass_rows[:] = 0.0
        for j in range(m + 1):
            c = columns[j]
            for i in range(n):
                mass_rows[i] += transposed[j, i] * c
        worst = 0.0
        for i in range(n):
            gap = abs(rows[i] * mass_rows[i] - 1.0)
            if gap > worst:
                worst = gap
        if worst < tol:
            break
        for i in range(n):
            rows[i] = 1.0 / max(mass_rows[i], _TINY)
        mass_columns[:] = 0.0
        for i in range(n + 1):
            r = rows[i]
            for j in range(m):
                mass_columns[j] += kernel[i, j] * r
        for j in range(m):
            columns[j] = 1.0 / max(mass_columns[j], _TINY)


@njit(cache=True)
def _nearest_rotation(matrix):
    dim = matrix.shape[0]
    if dim == 2:
        angle = np.arctan2(matrix[1, 0] - matrix[0, 1], matrix[0, 0] + matrix[1, 1])
        c, s = np.cos(angle), np.sin(angle)
        out = np.empty((2, 2))
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = c, -s, s, c
        return out
    left, _, right = np.linalg.svd(matrix)
    sign = np.sign(np.linalg.det(left @ right))
    if sign == 0:
        sign = 1.0
    left[:, dim - 1] *= sign
    return left @ right


@njit(cache=True)
def _cholesky(gram):
    """In place, the upper factor U (U^T U = gram) in the upper triangle; False if a pivot is
    not safely positive. Row-oriented updates: no loop waits on the sum of the one before."""
    p = gram.shape[0]
    largest = 0.0
    for k in range(p):
        largest = max(largest, gram[k, k])
    for k in range(p):
        pivot = gram[k, k]
        if not pivot > _PIVOT_RATIO * largest:
            return False
        pivot = np.sqrt(pivot)
        gram[k, k] = pivot
        for j in range(k + 1, p):
            gram[k, j] /= pivot
        for i in range(k + 1, p):
            factor = gram[k, i]
            for j in range(i, p):
                gram[i, j] -= factor * gram[k, j]
    return True


@njit(cache=True)
def _cholesky_solve(factor, rhs):
    """Solve U^T U x = rhs (p, d) in place, U the upper factor of :func:`_cholesky`."""
    p, d = rhs.shape
    for s in range(p):
        for c in range(d):
            rhs[s, c] /= factor[s, s]
        for i in range(s + 1, p):
            coefficient = factor[s, i]
            for c in range(d):
                rhs[i, c] -= coefficient * rhs[s, c]
    for i in range(p - 1, -1, -1):
        for c in range(d):
            rhs[i, c] /= factor[i, i]
        for s in range(i):
            coefficient = factor[s, i]
            for c in range(d):
                rhs[s, c] -= coefficient * rhs[i, c]


@njit(cache=True)
def _gradient(design, weights, residual_rhs, bending, lam, alpha, pull, solution, out):
    """Minus the gradient of Eq. (6)'s objective at `solution` (the normal-equation residual),
    computed from the unsquared data residual."""
    n_points, p = design.shape
    dim = residual_rhs.shape[1]
    n_gamma = bending.shape[0]
    residual = (residual_rhs - design @ solution) * weights[:, None]
    out[:] = design.T @ residual
    if lam > 0 and n_gamma > 0:
        out[:n_gamma] -= lam * (bending @ solution[:n_gamma])
    if alpha > 0:
        for a in range(dim):
            for c in range(dim):
                out[n_gamma + 1 + a, c] += alpha * (pull[a, c] - solution[n_gamma + 1 + a, c])


@njit(cache=True)
def _fit(design, bending, bending_root, weights, residual_rhs, lam, alpha, pull):
    """Unknowns [gamma; delta] of Eq. (6) (see TPSBasis.fit), (p, d)."""
    n_points, p = design.shape
    dim = residual_rhs.shape[1]
    n_gamma = bending.shape[0]
    weighted = design * weights[:, None]
    gram = weighted.T @ design
    rhs = weighted.T @ residual_rhs
    if lam > 0:
        for a in range(n_gamma):
            for b in range(a, n_gamma):
                gram[a, b] += lam * bending[a, b]
    if alpha > 0:
        for a in range(dim):
            gram[n_gamma + 1 + a, n_gamma + 1 + a] += alpha
            for c in range(dim):
                rhs[n_gamma + 1 + a, c] += alpha * pull[a, c]
    if _cholesky(gram):
        _cholesky_solve(gram, rhs)
        correction = np.empty((p, dim))
        _gradient(design, weights, residual_rhs, bending, lam, alpha, pull, rhs, correction)
        _cholesky_solve(gram, correction)
        return rhs + correction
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
            target[i, c] = root * residual_rhs[i, c]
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
    return np.linalg.lstsq(stacked, target, rcond=_RANK_TOLERANCE)[0]


@njit(cache=True)
def anneal(
    x,
    y,
    linears,
    translations,
    temperatures,
    lambdas,
    inner_iterations,
    outlier_distance,
    sinkhorn_iterations,
    sinkhorn_tol,
    affine_regularization,
    pairs,
    basis_shift,
    basis_scale,
    power,
    u,
    kernel_matrix,
    null_space,
    bending_root,
    design,
):
    """Anneal every start; returns kernel weights (S, N, d), linear parts (S, d, d),
    translations (S, d) of the fitted TPS (in the basis' normalised units), the warped source
    (S, N, d) and the final correspondence (S, N + 1, N' + 1)."""
    starts, n, dim = linears.shape[0], x.shape[0], x.shape[1]
    m = y.shape[0]
    n_gamma = null_space.shape[1]
    bending = bending_root.T @ bending_root
    out_weights = np.zeros((starts, n, dim))
    out_linear = np.empty((starts, dim, dim))
    out_translation = np.empty((starts, dim))
    out_warped = np.empty((starts, n, dim))
    out_match = np.empty((starts, n + 1, m + 1))
    kernel = np.empty((n + 1, m + 1))
    transposed = np.empty((m + 1, n + 1))
    rows, columns = np.empty(n + 1), np.empty(m + 1)
    mass_rows, mass_columns = np.empty(n), np.empty(m)
    targets = np.empty((n, dim))
    mass = np.empty(n)
    residual_rhs = np.empty((n, dim))
    eye = np.eye(dim)
    for start in range(starts):
        linear = linears[start].copy()
        translation = translations[start].copy()
        warped = x @ linear
        for i in range(n):
            for a in range(dim):
                warped[i, a] += translation[a]
        kernel_weights = np.zeros((n, dim))
        for step in range(temperatures.shape[0] + 1):
            last = step == temperatures.shape[0]
            temperature = temperatures[min(step, temperatures.shape[0] - 1)]
            repeats = 1 if last else inner_iterations
            for _ in range(repeats):
                _kernel(warped, y, temperature, outlier_distance, pairs, kernel)
                for i in range(n + 1):
                    for j in range(m + 1):
                        transposed[j, i] = kernel[i, j]
                _sinkhorn(
                    kernel,
                    transposed,
                    sinkhorn_iterations,
                    sinkhorn_tol,
                    rows,
                    columns,
                    mass_rows,
                    mass_columns,
                )
                if last:
                    for i in range(n + 1):
                        for j in range(m + 1):
                            out_match[start, i, j] = rows[i] * kernel[i, j] * columns[j]
                    break
                # Soft targets of Eq. (6) and their weights.
                for i in range(n):
                    total = 0.0
                    for a in range(dim):
                        targets[i, a] = 0.0
                    for j in range(m):
                        entry = rows[i] * kernel[i, j] * columns[j]
                        total += entry
                        for a in range(dim):
                            targets[i, a] += entry * y[j, a]
                    mass[i] = total
                    for a in range(dim):
                        targets[i, a] = targets[i, a] / total if total > 1e-12 else warped[i, a]
                lam = lambdas[step]
                pull = _nearest_rotation(linear) - eye
                lam_n = lam / basis_scale**power
                alpha_n = affine_regularization * lam / basis_scale**2
                for i in range(n):
                    for a in range(dim):
                        residual_rhs[i, a] = (targets[i, a] - basis_shift[a]) / basis_scale - u[
                            i, a
                        ]
                solution = _fit(
                    design, bending, bending_root, mass, residual_rhs, lam_n, alpha_n, pull
                )
                kernel_weights = null_space @ solution[:n_gamma]
                translation = solution[n_gamma].copy()
                linear = eye + solution[n_gamma + 1 :]
                bent = kernel_matrix @ kernel_weights
                warped = u @ linear
                for i in range(n):
                    for a in range(dim):
                        warped[i, a] = basis_shift[a] + basis_scale * (
                            (warped[i, a] + translation[a]) + bent[i, a]
                        )
        out_weights[start] = kernel_weights
        out_linear[start] = linear
        out_translation[start] = translation
        out_warped[start] = warped
    return out_weights, out_linear, out_translation, out_warped, out_match
