"""A simulated RGB-D camera, whichever engine renders it (`sim.engine.Scene.camera_image`:
PyBullet's TinyRenderer, MuJoCo's offscreen renderer, both headless): a pose, its metric depth
back-projected to world points, and which thing, and which of the rope's segments, each pixel
shows.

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

# Where the named placements look: the ground a 40 cm rope held at the root covers.
_LOOK_AT = (0.16, 0.08, 0.0)
PLACEMENTS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "overhead": ((0.16, 0.08, 1.0), _LOOK_AT),
    "oblique": ((0.16 - math.sqrt(0.5), 0.08, math.sqrt(0.5)), _LOOK_AT),
}
NEAR_M, FAR_M = 0.05, 5.0  # the renderers' clipping planes
# What a pixel shows (`DepthImage.shows`).
NOTHING, TABLE, ROPE, ARM, FIXTURE = range(5)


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


VIEWS = ("top", "perspective")


def view_pose(
    target: tuple[float, float, float],
    view: str = "top",
    width: int = 320,
    height: int = 240,
    distance: float | None = None,
) -> CameraPose:
    """A snapshot's camera around `target`: from above (`distance` default 1.2 m, the
    image's up along world y) or in perspective (1.4 m, 35 degrees above the table, from 30
    degrees round from behind -y), 45 degrees of vertical field of view."""
    if view not in VIEWS:
        raise ValueError(f"Expected `view` in {VIEWS}, got {view!r}.")
    x, y, z = target
    if view == "top":
        eye = (x, y, z + (distance or 1.2))
        return CameraPose(eye, target, width, height, 45.0, down_up=(0.0, 1.0, 0.0))
    away, yaw, pitch = distance or 1.4, math.radians(30.0), math.radians(35.0)
    eye = (
        x + away * math.cos(pitch) * math.sin(yaw),
        y - away * math.cos(pitch) * math.cos(yaw),
        z + away * math.sin(pitch),
    )
    return CameraPose(eye, target, width, height, 45.0)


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
        Metric depth along the camera's axis; FAR_M where nothing is drawn.
    shows : (H, W) int array
        What each pixel shows: NOTHING, TABLE, ROPE, ARM or FIXTURE.
    segment : (H, W) int array
        The rope's segment a ROPE pixel shows (0 at the root), -1 elsewhere.
    """

    pose: CameraPose
    rgb: np.ndarray
    depth_m: np.ndarray
    shows: np.ndarray
    segment: np.ndarray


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
