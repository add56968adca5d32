"""Pairwise distances between two small point sets, without importing scipy.spatial (which
costs most of a second at import). The same sums as scipy's cdist, coordinate by coordinate."""

from __future__ import annotations

import numpy as np


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a_i - b_j|^2 for a : (N, n), b : (M, n); returns (N, M)."""
    total = np.zeros((a.shape[0], b.shape[0]))
    for k in range(a.shape[1]):
        difference = a[:, k, None] - b[None, :, k]
        total += difference * difference
    return total


def distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a_i - b_j| for a : (N, n), b : (M, n); returns (N, M)."""
    return np.sqrt(squared_distances(a, b))
