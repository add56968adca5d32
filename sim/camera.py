"""A simulated RGB-D camera: PyBullet's TinyRenderer (DIRECT mode, no display), its depth
buffer made metric and back-projected to world points, its segmentation mask telling which
body and link each pixel shows.

The camera is mounted in the frame of the arms' fixture (the root frame: origin at the root
gripper's hold, x along the root's heading, z up from the table), so that it sees every
state of the grid the same way, as a camera on the robot would. Named placements:

- ``overhead``: 1 m above the point 16 cm ahead of and 8 cm left of the root (the middle of
  the ground a 40 cm rope reaches), looking straight down;
- ``oblique``: 1 m from that point at 45 degrees of elevation, from behind the root.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

# Where the named placements look: the ground a 40 cm rope held at the root covers.
_LOOK_AT = (0.16, 0.08, 0.0)
PLACEMENTS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "overhead": ((0.16, 0.08, 1.0), _LOOK_AT),
    "oblique": ((0.16 - math.sqrt(0.5), 0.08, math.sqrt(0.5)), _LOOK_AT),
}
NEAR_M, FAR_M = 0.05, 5.0  # the renderer's clipping planes


@dataclass(frozen=True)
class CameraPose:
    """A pinhole camera in world coordinates: where it is, what it looks at, its image size
    and vertical field of view."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    width: int
    height: int
    fov_deg: float
    # The image's up where the camera looks straight down (else world z): the root's heading.
    down_up: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The camera's forward, right and up unit vectors (world)."""
        forward = np.subtract(self.target, self.eye).astype(float)
        forward /= np.linalg.norm(forward)
        hint = np.array(self.down_up) if abs(forward[2]) > 0.999 else np.array([0.0, 0, 1])
        right = np.cross(forward, hint)
        right /= np.linalg.norm(right)
        return forward, right, np.cross(right, forward)


def mounted(
    root_pose: tuple[float, float, float],
    position: tuple[float, float, float],
    target: tuple[float, float, float],
    width: int,
    height: int,
    fov_deg: float,
) -> CameraPose:
    """The camera at `position` looking at `target`, both in the root frame of `root_pose`
    (x, y, heading), as a pose in the world: its image turns with the root, so that every
    state is seen the same way."""
    x, y, heading = root_pose
    c, s = math.cos(heading), math.sin(heading)

    def world(point):
        return (x + c * point[0] - s * point[1], y + s * point[0] + c * point[1], point[2])

    return CameraPose(world(position), world(target), width, height, fov_deg, (c, s, 0.0))


@dataclass(frozen=True)
class DepthImage:
    """One rendered frame.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
    depth_m : (H, W) array
        Metric depth along the camera's axis (the renderer's non-linear buffer linearised);
        FAR_M where nothing is drawn.
    body : (H, W) int array
        The PyBullet body each pixel shows (-1: none).
    link : (H, W) int array
        Its link index (-1: the base).
    """

    pose: CameraPose
    rgb: np.ndarray
    depth_m: np.ndarray
    body: np.ndarray
    link: np.ndarray


def render(client: int, pose: CameraPose) -> DepthImage:
    """Render `pose`'s view of the scene in `client` with TinyRenderer."""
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
    link = np.where(drawn, (mask >> 24) - 1, -1)
    rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (*shape, 4))[:, :, :3]
    return DepthImage(pose, rgb, linear_depth(buffer), body, link)


def linear_depth(buffer: np.ndarray, near: float = NEAR_M, far: float = FAR_M) -> np.ndarray:
    """Metric depth from the renderer's depth buffer in [0, 1] (OpenGL's perspective mapping:
    0 at `near`, 1 at `far`, hyperbolic between)."""
    return far * near / (far - (far - near) * buffer)


def back_project(pose: CameraPose, depth_m: np.ndarray, rows, columns) -> np.ndarray:
    """World points (K, 3) of the pixels (`rows`, `columns`) at their metric depths
    (`depth_m` of those pixels, along the camera's axis)."""
    forward, right, up = pose.axes()
    tan_y = math.tan(math.radians(pose.fov_deg) / 2)
    tan_x = tan_y * pose.width / pose.height
    # Pixel centres in normalised device coordinates, x to the right and y up.
    ndc_x = (2.0 * (np.asarray(columns) + 0.5) / pose.width) - 1.0
    ndc_y = 1.0 - (2.0 * (np.asarray(rows) + 0.5) / pose.height)
    rays = forward + (ndc_x * tan_x)[:, None] * right + (ndc_y * tan_y)[:, None] * up
    return np.asarray(pose.eye) + np.asarray(depth_m)[:, None] * rays


def structured_light_sigma_m(depth_m):
    """Axial depth noise of a structured-light sensor (Kinect v1 class): Nguyen, Izadi and
    Lovell, "Modeling Kinect Sensor Noise for Improved 3D Reconstruction and Tracking",
    3DIMPVT 2012: sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 m, z in metres (1.9 mm at 1 m)."""
    return 0.0012 + 0.0019 * (np.asarray(depth_m) - 0.4) ** 2
