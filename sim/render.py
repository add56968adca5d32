"""PyBullet's TinyRenderer (DIRECT mode, no display): the depth camera's frames and headless
snapshots of a scene."""

from __future__ import annotations

import numpy as np
import pybullet as p
from tsmrpm_bench.sim.camera import (
    FAR_M,
    NEAR_M,
    NOTHING,
    VIEWS,
    CameraPose,
    DepthImage,
    linear_depth,
)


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


def camera_image(client: int, pose: CameraPose, shows: dict[int, int], rope: int) -> DepthImage:
    """Render `pose`'s view of the scene in `client`: what each pixel shows by its body
    (`shows`: body -> `sim.camera` code) and the segment of `rope`'s body (its link + 1)."""
    view = p.computeViewMatrix(
        cameraEyePosition=list(pose.eye),
        cameraTargetPosition=list(pose.target),
        cameraUpVector=list(pose.axes()[2]),
        physicsClientId=client,
    )
    projection = p.computeProjectionMatrixFOV(
        fov=pose.fov_deg,
        aspect=pose.width / pose.height,
        nearVal=NEAR_M,
        farVal=FAR_M,
        physicsClientId=client,
    )
    _, _, rgba, depth, segmentation = p.getCameraImage(
        pose.width,
        pose.height,
        view,
        projection,
        renderer=p.ER_TINY_RENDERER,
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client,
    )
    shape = (pose.height, pose.width)
    buffer = np.reshape(np.asarray(depth, dtype=float), shape)
    mask = np.reshape(np.asarray(segmentation, dtype=np.int64), shape)
    # The mask holds body + ((link + 1) << 24) where a body is drawn, -1 elsewhere.
    drawn = mask >= 0
    body = np.where(drawn, mask & ((1 << 24) - 1), -1)
    codes = np.full(max(body.max(), *shows) + 2, NOTHING)  # codes[-1]: nothing drawn
    for shown, code in shows.items():
        codes[shown] = code
    segment = np.where(body == rope, mask >> 24, -1)  # link -1, the base, is segment 0
    rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (*shape, 4))[:, :, :3]
    return DepthImage(pose, rgb, linear_depth(buffer), codes[body], segment)
