"""The yardstick of `tsmrpm-bench perf`: TPS-RPM as a user would write it in a page of NumPy.

Chui and Rangarajan's algorithm with the paper's schedule (Section V: T from 0.05 down to 1e-5
at rate 0.93, lambda = T / T0 scaled from 1, one start from the identity, outlier row and
column at 0.1 m), ten Sinkhorn passes per step and the regularised TPS solved as one dense
linear system, with none of the library's safeguards (no rank-revealing solve, no affine pull,
no rigid starts, no units check). It is timed, not trusted: the library's `tps_rpm` is the
method; this is what its speed is measured against.
"""

from __future__ import annotations

import numpy as np


def _tps_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    distances = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    if a.shape[1] == 3:
        return -distances
    with np.errstate(divide="ignore", invalid="ignore"):
        values = distances**2 * np.log(distances)
    return np.where(distances > 0, values, 0.0)


def baseline_tps_rpm(
    source: np.ndarray,
    target: np.ndarray,
    T0: float = 0.05,
    T_min: float = 1e-5,
    rate: float = 0.93,
    lam0: float = 1.0,
    outlier_distance: float = 0.1,
    sinkhorn_passes: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """Register `source` (N, n) onto `target` (M, n); returns the warped source (N, n) and the
    correspondence (N, M)."""
    n, dim = source.shape
    m = len(target)
    gram = _tps_kernel(source, source)
    affine = np.hstack([np.ones((n, 1)), source])
    system = np.zeros((n + dim + 1, n + dim + 1))
    system[:n, n:] = affine
    system[n:, :n] = affine.T
    warped = source.copy()
    temperature, lam = T0, lam0
    while temperature > T_min:
        squared = ((warped[:, None, :] - target[None, :, :]) ** 2).sum(axis=2)
        match = np.full((n + 1, m + 1), np.exp(-(outlier_distance**2) / (2 * temperature)))
        match[:n, :m] = np.exp(-squared / (2 * temperature))
        match[n, m] = 0.0
        match /= temperature
        for _ in range(sinkhorn_passes):
            match[:n] /= match[:n].sum(axis=1, keepdims=True) + 1e-300
            match[:, :m] /= match[:, :m].sum(axis=0, keepdims=True) + 1e-300
        inlier = match[:n, :m]
        mass = inlier.sum(axis=1)
        goals = np.where(mass[:, None] > 1e-12, inlier @ target / (mass[:, None] + 1e-300), warped)
        system[:n, :n] = gram + lam * np.eye(n)
        rhs = np.vstack([goals, np.zeros((dim + 1, dim))])
        solution = np.linalg.solve(system, rhs)
        warped = gram @ solution[:n] + affine @ solution[n:]
        temperature *= rate
        lam *= rate
    return warped, match[:n, :m]
