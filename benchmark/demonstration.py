"""Demonstrations: a scripted teacher performs a task on the training rope in the simulation.

The teacher stands in for the paper's human operator and uses the trials' arms, IK and grasps.
Every frame records the rope's nodes and the free gripper's pose when the gripper reached that
frame's waypoint; frame 0 is the rope as grasped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tsmrpm_bench.grid import TRAINING_STATE, RopeState
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import execute
from tsmrpm_bench.sim.scene import Scene

# The straightening teacher never takes the free end farther from the root than this.
STRAIGHTEN_REACH = 0.99
# Winding: the rope lies straight along x and the shaft stands beside its middle.
WIND_TRAINING_STATE = RopeState(0.0, 0.0, 0.0, 0.20, 180.0)


@dataclass(frozen=True)
class Demonstration:
    """A recorded demonstration, in the world frame of the training scene (root at the origin,
    heading +x).

    Attributes
    ----------
    task : str
    grasp_index : int
        The training node the free gripper holds (the free end).
    nodes : (K, N + 1, 3) array
        The rope at each frame.
    tcp_positions : (K, 3) array
    tcp_rotations : (K, 3, 3) array
        The free gripper's pose at each frame.
    final_nodes : (N + 1, 3) array
        The rope at rest after the last frame: the shape trials are compared with.
    """

    task: str
    grasp_index: int
    nodes: np.ndarray
    tcp_positions: np.ndarray
    tcp_rotations: np.ndarray
    final_nodes: np.ndarray

    def save(self, path: Path, settings: dict) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: v for k, v in asdict(self).items() if k not in ("task", "grasp_index")}
        temporary = path.with_suffix(".tmp.npz")
        np.savez(
            temporary,
            task=self.task,
            grasp_index=self.grasp_index,
            settings=json.dumps(settings, sort_keys=True),
            **arrays,
        )
        temporary.replace(path)

    @classmethod
    def load(cls, path: Path) -> tuple[Demonstration, dict]:
        with np.load(path) as data:
            demo = cls(
                task=str(data["task"]),
                grasp_index=int(data["grasp_index"]),
                nodes=data["nodes"],
                tcp_positions=data["tcp_positions"],
                tcp_rotations=data["tcp_rotations"],
                final_nodes=data["final_nodes"],
            )
            return demo, json.loads(str(data["settings"]))


@dataclass(frozen=True)
class TeacherPath:
    """The scripted teacher's free-end waypoints (frames, 2) and gripper yaws (frames,)."""

    waypoints: np.ndarray
    yaws: np.ndarray


@dataclass(frozen=True)
class Task:
    """A manipulation task: its training rope, whether a shaft stands beside the rope (in
    training and at test), and the teacher's path for a number of frames."""

    name: str
    training_state: RopeState
    has_shaft: bool
    teacher: Callable[[int, SimConfig], TeacherPath]


def shaft_position(task: str, nodes: np.ndarray, config: SimConfig) -> np.ndarray | None:
    """Where the shaft stands for a rope lying at `nodes` (planar, root first); None for tasks
    without one. It touches the rope's left side at the middle node, in training and at test."""
    if not TASKS[task].has_shaft:
        return None
    middle = len(nodes) // 2
    tangent = nodes[middle + 1] - nodes[middle - 1]
    normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
    return nodes[middle] + (config.shaft_radius_m + config.rope.radius_m) * normal


def _straighten(frames: int, config: SimConfig) -> TeacherPath:
    """Open the L's corner from theta_c to 180 deg, keeping the far side straight, but never
    take the free end farther from the root than STRAIGHTEN_REACH of the rope's length."""
    length, state = config.rope.length_m, TRAINING_STATE
    t = np.linspace(0.0, 1.0, frames)
    heading = np.radians(180.0 - state.theta_c_deg) * (1.0 - t)
    side = length - state.l0_m
    ends = np.column_stack([state.l0_m + side * np.cos(heading), side * np.sin(heading)])
    reach = np.linalg.norm(ends, axis=1)
    ends *= np.minimum(1.0, STRAIGHTEN_REACH * length / reach)[:, None]
    return TeacherPath(waypoints=ends, yaws=heading)


def _wind(frames: int, config: SimConfig) -> TeacherPath:
    """Swing the free end about the shaft until the far half has wrapped a quarter turn around
    it (the rope leaves the shaft's side heading +y), keeping 5 mm of slack."""
    length = config.rope.length_m
    t = np.linspace(0.0, 1.0, frames)
    nodes = WIND_TRAINING_STATE.nodes(length, config.rope.segments)
    centre = shaft_position("wind", nodes, config)
    wrap = config.shaft_radius_m + config.rope.radius_m
    start = np.array([length / 2, -centre[1]])
    end = np.array([wrap, length / 2 - np.pi / 2 * wrap])
    angle = np.arctan2(start[1], start[0]) + t * (
        np.arctan2(end[1], end[0]) - np.arctan2(start[1], start[0])
    )
    reach = np.linalg.norm(start) + t * (np.linalg.norm(end) - np.linalg.norm(start)) - 0.005
    ends = centre + reach[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    return TeacherPath(waypoints=ends, yaws=np.radians(90.0) * t)


TASKS = {
    task.name: task
    for task in (
        Task("straighten", TRAINING_STATE, has_shaft=False, teacher=_straighten),
        Task("wind", WIND_TRAINING_STATE, has_shaft=True, teacher=_wind),
    )
}


def record(task: str, frames: int, scene: Scene) -> Demonstration:
    """Perform `task` on its training rope in `scene`; raises RuntimeError if it fails."""
    config = scene.config
    nodes = TASKS[task].training_state.nodes(config.rope.length_m, config.rope.segments)
    path = TASKS[task].teacher(frames, config)
    shaft = shaft_position(task, nodes, config)
    result = execute(
        scene,
        nodes,
        (0.0, 0.0, 0.0),
        config.rope.segments,
        path.waypoints,
        path.yaws,
        shaft_xy=None if shaft is None else tuple(shaft),
    )
    if result.status != "ok" or result.severed or len(result.frame_nodes) != frames:
        raise RuntimeError(
            f"The {task} demonstration failed: status {result.status}, severed "
            f"{result.severed}, {len(result.frame_nodes)} of {frames} frames. {result.error}"
        )
    return Demonstration(
        task=task,
        grasp_index=config.rope.segments,
        nodes=result.frame_nodes,
        tcp_positions=result.frame_tcp_positions,
        tcp_rotations=result.frame_tcp_rotations,
        final_nodes=result.final_nodes,
    )


def load_or_record(folder: Path, task: str, frames: int, config: SimConfig) -> Demonstration:
    """The demonstration saved in `folder` (OUT/demos) if it was recorded with these settings;
    recorded and saved otherwise. A saved one with other settings is an error."""
    path = Path(folder) / f"{task}.npz"
    settings = {"task": task, "frames": frames, "simulation": asdict(config)}
    settings = json.loads(json.dumps(settings))
    if path.exists():
        demo, saved = Demonstration.load(path)
        if saved != settings:
            raise ValueError(
                f"{path} was recorded with other settings than this run's; use another "
                "output folder or delete it."
            )
        return demo
    with Scene(config) as scene:
        demo = record(task, frames, scene)
    demo.save(path, settings)
    return demo
