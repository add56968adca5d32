"""Ropes and demonstrations shared by the library's tests."""

import numpy as np


def l_rope(first_side=0.2, corner_deg=90.0, heading_deg=0.0, root=(0.0, 0.0), nodes=21, length=0.4):
    """A root-first L: a straight first side, a left turn by (180 - corner_deg), the rest."""
    arc = np.linspace(0.0, length, nodes)
    heading = np.radians(heading_deg)
    second = heading + np.radians(180.0 - corner_deg)
    return (
        np.asarray(root, dtype=float)
        + np.minimum(arc, first_side)[:, None] * [np.cos(heading), np.sin(heading)]
        + np.maximum(arc - first_side, 0.0)[:, None] * [np.cos(second), np.sin(second)]
    )


def straightening_demo(frames=6, **rope):
    """The equal-sided L opened at its corner until straight along its first side: (T, N, 2)."""
    return np.stack(
        [l_rope(corner_deg=90.0 + 90.0 * t / (frames - 1), **rope) for t in range(frames)]
    )


def rotation_2d(angle):
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def random_curve(rng, nodes, dim=2, turn=0.6):
    """A root-first polyline with random segment lengths and smoothly random turns."""
    lengths = rng.uniform(0.01, 0.03, nodes - 1)
    if dim == 2:
        headings = np.cumsum(rng.uniform(-turn, turn, nodes - 1))
        steps = np.column_stack([np.cos(headings), np.sin(headings)])
    else:
        steps = np.cumsum(rng.normal(size=(nodes - 1, 3)), axis=0) + [3.0, 0.0, 0.0]
        steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    return np.vstack([np.zeros(dim), np.cumsum(steps * lengths[:, None], axis=0)])


def assert_proper_rotations(rotations, atol=1e-12):
    """Every (n, n) matrix in `rotations` is orthonormal with determinant +1."""
    identity = np.broadcast_to(np.eye(rotations.shape[-1]), rotations.shape)
    np.testing.assert_allclose(rotations.transpose(0, 2, 1) @ rotations, identity, atol=atol)
    np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=atol)
