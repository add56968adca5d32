"""Headless snapshots of a scene with PyBullet's TinyRenderer, saved as PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pybullet as p

VIEWS = ("top", "perspective")


def snapshot(
    client: int,
    target: tuple[float, float, float],
    view: str = "top",
    width: int = 320,
    height: int = 240,
    distance: float | None = None,
) -> np.ndarray:
    """An RGB image (height, width, 3) of the scene around `target`, from above or in
    perspective, the camera `distance` metres away (default 1.2 from above, 1.4 in
    perspective)."""
    if view not in VIEWS:
        raise ValueError(f"Expected `view` in {VIEWS}, got {view!r}.")
    if view == "top":
        view_matrix = p.computeViewMatrix(
            cameraEyePosition=[target[0], target[1], target[2] + (distance or 1.2)],
            cameraTargetPosition=list(target),
            cameraUpVector=[0, 1, 0],
            physicsClientId=client,
        )
    else:
        view_matrix = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(target),
            distance=distance or 1.4,
            yaw=30.0,
            pitch=-35.0,
            roll=0.0,
            upAxisIndex=2,
            physicsClientId=client,
        )
    projection = p.computeProjectionMatrixFOV(
        fov=45.0, aspect=width / height, nearVal=0.05, farVal=5.0, physicsClientId=client
    )
    _, _, rgba, _, _ = p.getCameraImage(
        width,
        height,
        view_matrix,
        projection,
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]


def root_view_target(
    root_pose: tuple[float, float, float], rope_length_m: float
) -> tuple[float, float, float]:
    """A camera target that frames a rope held at `root_pose` (x, y, heading in rad) and the
    ground it can reach: 40% of its length ahead of the root and 20% to its left, so a view
    from above at 2.25 rope lengths shows the rope in every pose of the grid the same way."""
    x, y, heading = root_pose
    ahead, left = 0.4 * rope_length_m, 0.2 * rope_length_m
    c, s = np.cos(heading), np.sin(heading)
    return (x + c * ahead - s * left, y + s * ahead + c * left, 0.0)


def save_snapshot(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB image as PNG; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, image)
    return path
