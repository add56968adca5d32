"""The `camera` observation: the rope as a simulated depth camera sees it.

Before a step the scene is rendered from the configured camera (`sim.camera`), the pixels
the segmentation mask gives to the rope are back-projected to world points, with a
structured-light sensor's depth noise where asked, and averaged per voxel. What the methods
get (`records.Observation`):

- `points`: the root first (where the root gripper holds it: the robot knows its own gripper),
  then the cloud, in the task's dimensions (the table's plane for the planar tasks);
- `rope`: the rope traced in that cloud from the root with its known length
  (`tsmrpm.trace_rope`), the rope's nodes in order, or None where tracing failed;
- `rope_length_m` and `root_pose`, as for the nodes.

The arms and grippers are in the image and hide the rope they cover. A camera that sees none
of the rope makes the trial `unobserved` (`Unobserved`). With ``camera = "nodes"`` the
model observes the rope's nodes instead, exactly or (with `depth_noise`) each but the root
with isotropic Gaussian noise of the sensor's axial sigma at 1 m (1.9 mm): the reference the
camera's rows are compared with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from tsmrpm_bench.methods import MethodDefaults
from tsmrpm_bench.plugins import hook
from tsmrpm_bench.records import (
    Column,
    Observation,
    ObservationDefaults,
    Observed,
    expected_type,
    register_observation,
)

from tsmrpm import polyline_distance, trace_rope

if TYPE_CHECKING:  # the environments' extra: imported where a space is made
    import gymnasium

CAMERAS = ("nodes", "overhead", "oblique", "custom")
MAX_PIXELS = 1920 * 1080
MAX_CLOUD_POINTS = 1024  # a cloud in the Gymnasium observation (320 x 240 sees about 200)
# The keys of [observation.camera]; `placement` is the model's `camera`.
CAMERA_KEYS = ("placement", "width", "height", "fov_deg", "position", "target")
# Where a config sets the settings whose type a wrong value is named by.
CONFIG_NAMES = {
    "camera": "observation.camera.placement",
    "width": "observation.camera.width",
    "height": "observation.camera.height",
    "fov_deg": "observation.camera.fov_deg",
    "depth_noise": "observation.depth_noise",
    "voxel_m": "observation.voxel_m",
}


class Unobserved(RuntimeError):
    """The camera saw none of the rope: the trial's status is `unobserved`."""


@dataclass(frozen=True)
class CameraObservation(ObservationDefaults):
    """A depth camera's view of the rope (the config's ``[observation]`` with
    ``model = "camera"``).

    Attributes
    ----------
    camera : {"overhead", "oblique", "custom", "nodes"}
        A named placement (`sim.camera.PLACEMENTS`), `position` and `target`
        ("custom"), or the rope's nodes (the reference).
    depth_noise : bool
        Structured-light depth noise (`sim.camera.structured_light_sigma_m`).
    width, height : int
        Image size in pixels.
    fov_deg : float
        Vertical field of view.
    position, target : (3,) tuples
        A custom camera's eye and the point it looks at, in the root frame (m).
    voxel_m : float
        Edge of the voxels the cloud is averaged in (0: every pixel's point).
    """

    camera: str = "overhead"
    depth_noise: bool = False
    width: int = 320
    height: int = 240
    fov_deg: float = 60.0
    position: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None
    voxel_m: float = 0.004

    name: ClassVar[str] = "camera"
    needs_scene: ClassVar[bool] = True
    columns: ClassVar[tuple[Column, ...]] = (
        Column("camera", "str", "the camera: a named placement, custom, or nodes (the reference)"),
        Column("depth_noise", "bool", "structured-light depth noise on the camera's depth"),
    )
    # Measured on each trial's first observation.
    measured: ClassVar[tuple[Column, ...]] = (
        Column("cloud_points", "int", "points of the cloud the methods got (the root aside)"),
        Column(
            "trace_distance_m",
            "float",
            "symmetric mean point-to-polyline distance of the traced rope to the true one (m)",
            summary="spread",
            label="trace distance",
            scale=1e3,
            unit="mm",
            digits=2,
        ),
        Column("trace_error", "str", "why the rope could not be traced (empty when it was)"),
    )

    def __post_init__(self):
        if self.camera not in CAMERAS:
            raise ValueError(f"Expected `camera` in {CAMERAS}, got {self.camera!r}.")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"Expected `{name}` a positive number of pixels, got {value!r}.")
        if self.width * self.height > MAX_PIXELS:
            size = f"{self.width} x {self.height}"
            raise ValueError(
                f"Expected `width` x `height` at most {MAX_PIXELS} pixels, got {size}."
            )
        if not 1.0 <= self.fov_deg <= 170.0:
            raise ValueError(f"Expected `fov_deg` in [1, 170], got {self.fov_deg}.")
        if not 0.0 <= self.voxel_m <= 0.05:
            raise ValueError(f"Expected `voxel_m` in [0, 0.05] m, got {self.voxel_m}.")
        custom = self.position is not None or self.target is not None
        if (self.camera == "custom") != custom or (custom and None in (self.position, self.target)):
            raise ValueError(
                "Expected `position` and `target` both with camera 'custom', and neither with a "
                f"named camera; got camera {self.camera!r}, position {self.position}, target "
                f"{self.target}."
            )
        if custom:
            assert self.position is not None and self.target is not None
            for name in ("position", "target"):
                if len(getattr(self, name)) != 3:
                    raise ValueError(f"Expected `{name}` (x, y, z), got {getattr(self, name)}.")
            if self.position[2] <= 0.0:
                raise ValueError(
                    "Expected the camera's `position` above the table (z > 0), got "
                    f"{self.position}."
                )
            if math.dist(self.position, self.target) < 1e-3:
                raise ValueError(
                    "Expected the camera's `target` at least 1 mm from its `position`, got "
                    f"{self.target} and {self.position}."
                )

    @classmethod
    def settings_of(cls, table: dict[str, Any]) -> dict[str, Any]:
        """``[observation]`` with its ``[observation.camera]`` table's keys as the model's
        fields: `placement` as `camera`, `position` and `target` as tuples (a `position`
        alone makes the camera "custom")."""
        table = dict(table)
        camera = table.pop("camera", None)
        if camera is not None:
            if not isinstance(camera, dict):
                raise ValueError(
                    "observation.camera must be a table, [observation.camera], of "
                    f"{', '.join(sorted(CAMERA_KEYS))}"
                )
            for key, value in camera.items():
                if key not in CAMERA_KEYS:
                    raise ValueError(f"unknown key '{key}' in [observation.camera]")
                if key in ("position", "target"):
                    if not (isinstance(value, list) and len(value) == 3
                            and all(_is_number(v) for v in value)):  # fmt: skip
                        raise ValueError(f"observation.camera.{key} must be [x, y, z] in metres")
                    value = tuple(float(v) for v in value)
                table["camera" if key == "placement" else key] = value
            if "position" in table and "camera" not in table:
                table["camera"] = "custom"
        return super().settings_of(table)

    @classmethod
    def configured(cls, settings: dict[str, Any]) -> CameraObservation:
        for key, value in settings.items():
            if key in CONFIG_NAMES and (expected := expected_type(getattr(cls, key), value)):
                raise ValueError(f"{CONFIG_NAMES[key]} must be {expected}, got {value!r}")
        return super().configured(settings)

    def registration_note(self, methods) -> str:
        """On a cloud the methods that plan from the traced rope register onto it, the others
        onto the cloud, each its own registration."""
        traced = [m.label for m in methods if hook(m, "plans_on_traced_rope", MethodDefaults)]
        cloud = [m.label for m in methods if not hook(m, "plans_on_traced_rope", MethodDefaults)]
        parts = []
        if cloud:
            parts.append(f"{_and(cloud)} onto the cloud")
        if traced:
            parts.append(f"{_and(traced)} onto the rope traced in it")
        return (
            "Each method's registration time is the registration it plans from plus its own "
            f"transfer. On a camera's cloud the training rope is registered {' and '.join(parts)}, "
            "each method its own registration (the tracing is the observation's, not counted); "
            "on the nodes (camera = nodes) the methods of one kind of registration share it, as "
            "in the paper's run."
        )

    def report_figures(self, trials, config, demo, folder):
        """The camera trial figure (`camera_figure`): what a camera saw and the plans made of
        it; it replays the trial, so it needs the run's engine."""
        from tsmrpm_bench.report.figures import Figures, replayable

        if blocked := replayable(config, demo, trials, ("camera_trial.png",)):
            return Figures(notes=(blocked,))
        from tsmrpm_bench.camera_figure import camera_trial

        return Figures(drawn=tuple(camera_trial(trials, config, demo, folder)))

    def observe(
        self,
        nodes: np.ndarray,
        rng: np.random.Generator,
        rope_length_m: float,
        root_pose: tuple[float, float, float],
        scene: Any = None,
    ) -> Observed:
        """Observe the rope lying at `nodes` (N + 1, D) in `scene` (built, the rope there)."""
        if self.camera == "nodes":
            return self._nodes(nodes, rng, rope_length_m, root_pose)
        if scene is None:
            raise ValueError("Expected the scene to render: the camera observes a built scene.")
        cloud, segments = self.cloud(scene, rng, root_pose)
        if len(cloud) == 0:
            raise Unobserved(f"the {self.camera} camera sees none of the rope")
        points = with_root(nodes, cloud)
        # A grasp of a cloud point takes the rope where that point is: its nearest node.
        nearest = _nearest_nodes(cloud, segments, scene.rope.nodes())
        node_indices = np.concatenate([[0], nearest])
        rope, distance, error = self.trace(points, nodes, rope_length_m)
        observation = Observation(points, rope_length_m, root_pose, rope=rope, ordered=False)
        measured = {"cloud_points": len(cloud), "trace_distance_m": distance, "trace_error": error}
        return Observed(observation, node_indices, nodes, measured=measured)

    def pose(self, root_pose: tuple[float, float, float]):
        from tsmrpm_bench.sim import camera

        position, target = (
            (self.position, self.target)
            if self.camera == "custom"
            else camera.PLACEMENTS[self.camera]
        )
        assert position is not None and target is not None
        return camera.mounted(root_pose, position, target, self.width, self.height, self.fov_deg)

    def cloud(self, scene, rng, root_pose) -> tuple[np.ndarray, np.ndarray]:
        """The rope's points (K, 3) in `scene` as this camera sees them, averaged in voxels
        of the root frame, and the rope segment each shows (K,)."""
        from tsmrpm_bench.sim import camera
        from tsmrpm_bench.sim.records import root_frame

        pose = self.pose(root_pose)
        image = scene.camera_image(pose)
        rows, columns = np.nonzero(image.shows == camera.ROPE)
        depth = image.depth_m[rows, columns]
        if self.depth_noise:
            depth = depth + rng.normal(0.0, camera.structured_light_sigma_m(depth))
        points = camera.back_project(pose, depth, rows, columns)
        segments = image.segment[rows, columns]
        origin, rotation = root_frame(root_pose)
        points[:, :2] = (points[:, :2] - origin) @ rotation
        means, labels = _voxel_means(points, segments, self.voxel_m)
        means[:, :2] = means[:, :2] @ rotation.T + origin
        return means, labels

    def trace(self, points, nodes, rope_length_m):
        """The rope traced from the root (or None) and its distance to the true rope."""
        try:
            rope = trace_rope(points[1:], points[0], rope_length_m, nodes=len(nodes))
        except ValueError as error:
            return None, None, str(error)
        return rope, float(polyline_distance(rope, nodes[:, : rope.shape[1]])), ""

    def _nodes(self, nodes, rng, rope_length_m, root_pose) -> Observed:
        from tsmrpm_bench.sim import camera

        noisy = nodes.copy()
        if self.depth_noise:  # the sensor's noise at 1 m on every node but the root
            sigma = float(camera.structured_light_sigma_m(1.0))
            noisy[1:] += rng.normal(0.0, sigma, noisy[1:].shape)
        observation = Observation(noisy, rope_length_m, root_pose)
        measured = {"cloud_points": len(nodes) - 1, "trace_distance_m": None, "trace_error": ""}
        return Observed(observation, np.arange(len(nodes)), nodes, measured=measured)

    def space(self, nodes: int, dim: int) -> gymnasium.spaces.Space:
        """A Dict of ``cloud`` (MAX_CLOUD_POINTS, dim: the root, then the cloud, zero beyond
        it; a larger cloud is subsampled evenly), ``seen`` (1 where ``cloud`` holds a point),
        ``rope`` (the rope traced in it, nodes x dim; zero where tracing failed) and
        ``traced``."""
        from gymnasium import spaces

        return spaces.Dict(
            {
                "cloud": spaces.Box(-np.inf, np.inf, (MAX_CLOUD_POINTS, dim), np.float64),
                "seen": spaces.MultiBinary(MAX_CLOUD_POINTS),
                "rope": spaces.Box(-np.inf, np.inf, (nodes, dim), np.float64),
                "traced": spaces.MultiBinary(1),
            }
        )

    def encode(self, observed: Observed, nodes: int) -> dict[str, np.ndarray]:
        """`observed` as `space` holds it."""
        observation = observed.observation
        points = observation.points
        if len(points) > MAX_CLOUD_POINTS:  # the root, then the cloud evenly subsampled
            kept = np.linspace(1, len(points) - 1, MAX_CLOUD_POINTS - 1).round().astype(int)
            points = points[np.concatenate([[0], kept])]
        cloud = np.zeros((MAX_CLOUD_POINTS, points.shape[1]))
        cloud[: len(points)] = points
        seen = np.zeros(MAX_CLOUD_POINTS, dtype=np.int8)
        seen[: len(points)] = 1
        traced = observation.rope is not None or observation.ordered
        rope = np.zeros((nodes, points.shape[1]))
        if traced:
            rope[:] = observation.rope if observation.rope is not None else observation.points
        return {"cloud": cloud, "seen": seen, "rope": rope, "traced": np.array([traced], np.int8)}


def with_root(nodes: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """The observed points: the root (node 0, where its gripper holds it), then the cloud, in
    the dimensions of `nodes`."""
    dim = nodes.shape[1]
    return np.vstack([nodes[:1, :dim], cloud[:, :dim]])


def _voxel_means(points: np.ndarray, labels: np.ndarray, voxel_m: float):
    """Points averaged per voxel of edge `voxel_m` (in the order of their voxels), each with
    the most common of its points' `labels`; unchanged for `voxel_m` 0."""
    if voxel_m <= 0.0 or len(points) == 0:
        return points, labels
    keys = np.floor(points / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    sums = np.zeros((len(counts), points.shape[1]))
    np.add.at(sums, inverse, points)
    votes = np.zeros((len(counts), int(labels.max()) + 1), dtype=np.int64)
    np.add.at(votes, (inverse, labels), 1)
    return sums / counts[:, None], votes.argmax(axis=1)


def _nearest_nodes(cloud: np.ndarray, segments: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """The rope node nearest each cloud point of its segment (segment k spans nodes k, k + 1)."""
    ends = np.stack([segments, segments + 1], axis=1)
    distances = np.linalg.norm(cloud[:, None, :] - nodes[ends], axis=2)
    return ends[np.arange(len(cloud)), distances.argmin(axis=1)]


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _and(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


register_observation(CameraObservation)
