"""Rotations: orthogonalisation of warped frames (Eq. 9), best-fit rotations, frames on a curve."""

from __future__ import annotations

import numpy as np

from tsmrpm._validation import SUPPORTED_DIMS, as_real_array

ORTHOGONALIZATIONS = ("svd", "cross")


def nearest_rotation(matrices: np.ndarray) -> np.ndarray:
    """Proper rotations closest in the Frobenius norm (polar factor): (..., n, n) -> (..., n, n)."""
    if matrices.shape[-2:] == (2, 2):  # the angle maximising tr(R^T A), in closed form
        angle = np.arctan2(
            matrices[..., 1, 0] - matrices[..., 0, 1], matrices[..., 0, 0] + matrices[..., 1, 1]
        )
        c, s = np.cos(angle), np.sin(angle)
        return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)
    left, _, right = np.linalg.svd(matrices)
    sign = np.sign(np.linalg.det(left @ right))
    left = left.copy()
    left[..., :, -1] *= np.where(sign == 0, 1.0, sign)[..., None]
    return left @ right


def check_orthogonalization(method: str, approach_axis: int | None, dim: int) -> None:
    """Raise ValueError unless `method` and `approach_axis` are valid for n = `dim` frames."""
    if not isinstance(method, str) or method not in ORTHOGONALIZATIONS:
        raise ValueError(f"Expected `orthogonalization` in {ORTHOGONALIZATIONS}, got {method!r}.")
    if approach_axis is not None and (
        isinstance(approach_axis, bool)
        or not isinstance(approach_axis, int | np.integer)
        or not 0 <= approach_axis < dim
    ):
        raise ValueError(f"Expected `approach_axis` in [0, {dim}), got {approach_axis!r}.")


def orthogonalize(
    matrices: np.ndarray, method: str = "svd", approach_axis: int | None = None
) -> np.ndarray:
    """orth() of Eq. (9): turn warped frames J R (..., n, n) into proper rotations.

    "svd" takes the nearest rotation (polar factor). "cross" keeps the direction of column
    `approach_axis` (the gripper's approach axis; default the last, z in 3D) exactly and makes
    the next column orthogonal to it (Gram-Schmidt), the last one completing a right-handed
    frame, as rapprentice does.
    Frames whose columns are degenerate fall back to "svd".

    `matrices` : (..., n, n) array, n = 2 or 3, real and finite.
    """
    matrices = as_real_array(matrices, "matrices")
    if matrices.ndim < 2 or matrices.shape[-1] != matrices.shape[-2]:
        raise ValueError(f"Expected `matrices` to have shape (..., n, n), got {matrices.shape}.")
    if matrices.shape[-1] not in SUPPORTED_DIMS:
        raise ValueError(
            f"Expected `matrices` to have shape (..., n, n) with n = 2 or 3, got {matrices.shape}."
        )
    return orthogonalize_checked(matrices, method, approach_axis)


def orthogonalize_checked(
    matrices: np.ndarray, method: str = "svd", approach_axis: int | None = None
) -> np.ndarray:
    """`orthogonalize` of finite float `matrices` (..., n, n) that are already checked."""
    dim = matrices.shape[-1]
    check_orthogonalization(method, approach_axis, dim)
    if method == "svd":
        return nearest_rotation(matrices)
    approach_axis = dim - 1 if approach_axis is None else approach_axis
    order = [(approach_axis + k) % dim for k in range(dim)]
    first = matrices[..., :, order[0]]
    first_norm = np.linalg.norm(first, axis=-1, keepdims=True)
    first = first / np.where(first_norm > 0, first_norm, 1.0)
    if dim == 2:  # the other column a quarter turn from it, so that det = +1
        turn = 1.0 if order[0] == 0 else -1.0
        second = turn * np.stack([-first[..., 1], first[..., 0]], axis=-1)
        columns = {order[0]: first, order[1]: second}
        valid = first_norm[..., 0] > 1e-12
    else:
        raw = matrices[..., :, order[1]]
        second = raw - np.sum(raw * first, axis=-1, keepdims=True) * first
        second_norm = np.linalg.norm(second, axis=-1, keepdims=True)
        second = second / np.where(second_norm > 0, second_norm, 1.0)
        columns = {order[0]: first, order[1]: second, order[2]: np.cross(first, second)}
        valid = (first_norm[..., 0] > 1e-12) & (second_norm[..., 0] > 1e-12)
    result = np.stack([columns[k] for k in range(dim)], axis=-1)
    return np.where(valid[..., None, None], result, nearest_rotation(matrices))


def best_rotation(source: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Proper rotation R minimising sum_ij w_ij |R s_i - t_j|^2 (weighted Kabsch, no shift).

    source : (N, n), target : (M, n), weights : (N, M) non-negative.
    """
    covariance = target.T @ weights.T @ source  # sum_ij w_ij t_j s_i^T
    if not np.any(covariance):
        return np.eye(source.shape[1])
    return nearest_rotation(covariance)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """3x3 rotation by `angle` about unit `axis` (Rodrigues)."""
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a to unit vector b, (n, n) for n = 2 or 3."""
    if len(a) == 2:
        angle = np.arctan2(a[0] * b[1] - a[1] * b[0], np.dot(a, b))
        return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis), float(np.dot(a, b))
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        # Half turn about any axis orthogonal to a.
        helper = np.eye(3)[np.argmin(np.abs(a))]
        orthogonal = np.cross(a, helper)
        return rotation_about(orthogonal / np.linalg.norm(orthogonal), np.pi)
    return rotation_about(axis / sine, np.arctan2(sine, cosine))


def frames_along(tangents: np.ndarray) -> np.ndarray:
    """A gripper frame per unit tangent, first column along it: (T, n) -> (T, n, n).

    2D: the yaw frame [t, t rotated by +90 deg]. 3D: the first frame has its third column (the
    approach axis) as close to straight down (-z) as the tangent allows, and each later frame is
    the previous one carried by the smallest rotation between consecutive tangents (parallel
    transport), so the frames turn no more than the tangent does.
    """
    if tangents.shape[1] == 2:
        normals = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)
        return np.stack([tangents, normals], axis=2)
    down = np.array([0.0, 0.0, -1.0])
    approach = down - np.dot(down, tangents[0]) * tangents[0]
    if np.linalg.norm(approach) < 1e-9:
        approach = np.array([1.0, 0.0, 0.0]) - tangents[0, 0] * tangents[0]
    approach /= np.linalg.norm(approach)
    frames = [np.column_stack([tangents[0], np.cross(approach, tangents[0]), approach])]
    for previous, current in zip(tangents[:-1], tangents[1:], strict=True):
        frames.append(rotation_between(previous, current) @ frames[-1])
    return np.stack(frames)
