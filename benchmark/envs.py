"""Gymnasium environments of the rope tasks: the benchmark's scene, observation and scores, the
free gripper driven one grasp or waypoint per action.

Importing this module registers ``tsmrpm/Straighten-v1`` (the paper config's task and states),
``tsmrpm/Wind-v1`` (the wind config's) and ``tsmrpm/Loop-v1`` (the loop config's, observed in
3D), each with its ``max_episode_steps``; ``gymnasium.make(id, config=...)`` takes any other
config (a shipped config's name, a path, or a `config.BenchConfig`). The ``-v0`` ids, with
version 0's Box action and observation and the sweep's rules, still work through
`LegacyInterface` and warn (DeprecationWarning); version 0.8 removes them.

An episode is one trial of the config, run through the sweep's own code paths: the trial
record and its observation (`trial.observe`), the IK tracking of `sim.execute.Run` one waypoint
at a time, and the task's scores (`trial.TrialRecorder`), so that its row is the sweep's row of
the same plan (`MethodPolicy` shows it for the transfer methods).

A *step* is a step of the task's demonstration, taken as `Run` takes it: the step's first
action begins it (`Run.begin_step`: the free arm's release and grasp, the root arm's as the
demonstration's, the rope settles), every later action is one waypoint (`Run.reach`), and the
waypoint whose action sets ``end_step`` ends it (`Run.end_step`: the rope settles and is
observed as the sweep observes it before the next step). Where a waypoint lies beyond the free
arm's workspace it is clipped into it, and a grasp of a node the other arm holds (or out of
reach) is refused, each with a penalty (``lenient``, the default; the sweep's rules end the
trial instead). docs/gym.md gives the spaces, the rules and the reward.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from tsmrpm_bench.camera import Unobserved
from tsmrpm_bench.config import BenchConfig, load_config
from tsmrpm_bench.demonstration import load_or_record, record
from tsmrpm_bench.methods import Method, MethodDefaults, make_plans
from tsmrpm_bench.plugins import hook, load_plugins
from tsmrpm_bench.records import (
    Demonstration,
    ObservationDefaults,
    Observed,
    Row,
    Status,
    error_message,
)
from tsmrpm_bench.sim.arm import REACH_M, SHOULDER_HEIGHT_M
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.sim.records import ARMS, Grasp, Motion, Step, root_frame
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.tasks import TASKS, RopeTask, to_root_frame
from tsmrpm_bench.trial import (
    TrialOutcome,
    TrialRecorder,
    first_observation,
    held_twice,
    observe,
    resolve,
)

# id -> (shipped config, max_episode_steps: 5 times the demonstration's actions, its waypoints
# and the action that begins each of its steps; a test holds them to the demonstrations).
ENVIRONMENTS = {
    "tsmrpm/Straighten-v1": ("paper", 55),
    "tsmrpm/Wind-v1": ("wind", 55),
    "tsmrpm/Loop-v1": ("loop", 150),
}
LEGACY_ENVIRONMENTS = {  # the deprecated id -> the id that replaces it
    "tsmrpm/Straighten-v0": "tsmrpm/Straighten-v1",
    "tsmrpm/Wind-v0": "tsmrpm/Wind-v1",
    "tsmrpm/Loop-v0": "tsmrpm/Loop-v1",
}
ACTION_FIELDS = ("x_m", "y_m", "z_m", "yaw_rad", "grasp", "release", "end_step")  # v0's Box
MAX_YAW_RAD = 2 * np.pi  # the methods' yaws are unwrapped: a turn either way from 0
POLICY = "policy"  # the `method` column of a policy's rows
# The free arm's workspace, gripper pointing down, as its IK reaches it from HOME at every yaw
# (measured on a grid of the arm's frame): from 0.25 m to 0.9 m of its base's axis on the
# table, to 0.85 m at 0.4 m up, within 170 degrees of its heading (joint 1's limits). The
# margins keep waypoints off the edges, where tracking may stall.
WORKSPACE_MIN_RADIUS_M = 0.30
WORKSPACE_MAX_RADIUS_M = 0.85
WORKSPACE_MAX_HEIGHT_M = 0.40
WORKSPACE_MAX_TURN_RAD = float(np.radians(150.0))
_EDGE = 1e-9  # m or rad: the rounding of a point clipped onto the workspace's edge


@lru_cache(maxsize=8)
def _recorded(task: str, frames: int, simulation: SimConfig) -> Demonstration:
    """The task's demonstration, recorded once per process in a scene of its own (as a run
    records it)."""
    with Scene(simulation) as scene:
        return record(task, frames, scene)


def _config(config: BenchConfig | str | Path) -> BenchConfig:
    if isinstance(config, BenchConfig):
        return config
    if not isinstance(config, str | Path):
        raise TypeError(
            "Expected `config` to be a BenchConfig, a shipped config's name or a path, got "
            f"{type(config).__name__}."
        )
    from tsmrpm_bench import configs

    return load_config(configs.resolve(config))


# -- the workspace and the spaces -----------------------------------------------------------


@dataclass(frozen=True)
class Workspace:
    """Where the free gripper may go in a trial: between `WORKSPACE_MIN_RADIUS_M` and
    `WORKSPACE_MAX_RADIUS_M` of its base's axis, within `WORKSPACE_MAX_TURN_RAD` of the
    base's heading, from the table to `WORKSPACE_MAX_HEIGHT_M` (m, world frame).

    Attributes
    ----------
    base_xy : (2,) tuple
        The free arm's base on the table.
    heading_rad : float
        The direction its base faces.
    """

    base_xy: tuple[float, float]
    heading_rad: float

    @classmethod
    def of(cls, root_pose: tuple[float, float, float], config: SimConfig) -> Workspace:
        """The workspace with the arms' fixture at `root_pose` (as `Scene.build` places it)."""
        origin, rotation = root_frame(root_pose)
        x, y, yaw = config.free_arm_base
        base = origin + rotation @ np.array([x, y])
        return cls((float(base[0]), float(base[1])), float(root_pose[2] + yaw))

    def _polar(self, point: np.ndarray) -> tuple[float, float]:
        offset = point[:2] - np.asarray(self.base_xy)
        turn = np.arctan2(offset[1], offset[0]) - self.heading_rad
        return float(np.hypot(*offset)), float(np.angle(np.exp(1j * turn)))

    def _around_base(self, point: np.ndarray) -> bool:
        # A point that `clip` put on the edge is in, whatever its last bits.
        radius, turn = self._polar(point)
        return (
            WORKSPACE_MIN_RADIUS_M - _EDGE <= radius <= WORKSPACE_MAX_RADIUS_M + _EDGE
            and abs(turn) <= WORKSPACE_MAX_TURN_RAD + _EDGE
        )

    def contains(self, point: np.ndarray) -> bool:
        """Whether `point` (3,) lies in the workspace (any height up to its top)."""
        return self._around_base(point) and point[2] <= WORKSPACE_MAX_HEIGHT_M

    def clip(self, point: np.ndarray) -> np.ndarray:
        """`point` (3,) with its distance from the base's axis, its turn from the heading and
        its height clipped to the workspace's; a point inside is returned unchanged."""
        clipped = np.array(point, dtype=float)
        if not self._around_base(clipped):
            radius, turn = self._polar(clipped)
            radius_in = float(np.clip(radius, WORKSPACE_MIN_RADIUS_M, WORKSPACE_MAX_RADIUS_M))
            turn_in = float(np.clip(turn, -WORKSPACE_MAX_TURN_RAD, WORKSPACE_MAX_TURN_RAD))
            heading = self.heading_rad + turn_in
            clipped[:2] = np.asarray(self.base_xy) + radius_in * np.array(
                [np.cos(heading), np.sin(heading)]
            )
        clipped[2] = np.clip(point[2], 0.0, WORKSPACE_MAX_HEIGHT_M)
        return clipped


def position_space(root_poses: list[tuple[float, float, float]], config: SimConfig) -> spaces.Box:
    """The free gripper's positions (3,): the box around its workspace for every one of
    `root_poses` (the arms' fixture stands at the root)."""
    bases = np.array([Workspace.of(pose, config).base_xy for pose in root_poses])
    low = [*(bases.min(axis=0) - WORKSPACE_MAX_RADIUS_M), 0.0]
    high = [*(bases.max(axis=0) + WORKSPACE_MAX_RADIUS_M), WORKSPACE_MAX_HEIGHT_M]
    return spaces.Box(np.array(low), np.array(high), dtype=np.float64)


def action_space(positions: spaces.Box, nodes: int) -> spaces.Dict:
    """The action: per driven arm (the free one; the root arm's entry comes with its own
    driving) a Dict of ``position`` (`positions`), ``yaw`` (1,) in [-MAX_YAW_RAD,
    MAX_YAW_RAD], ``grasp`` (a node of the `nodes`, -1 for none) and ``release``; and
    ``end_step``."""
    free = spaces.Dict(
        {
            "position": positions,
            "yaw": spaces.Box(-MAX_YAW_RAD, MAX_YAW_RAD, (1,), np.float64),
            "grasp": spaces.Discrete(nodes + 1, start=-1),
            "release": spaces.Discrete(2),
        }
    )
    return spaces.Dict({"free": free, "end_step": spaces.Discrete(2)})


def gripper_space(nodes: int) -> spaces.Dict:
    """A gripper's observation: its TCP's ``position`` (3,) and ``yaw`` (1,) in [-pi, pi],
    and the node it ``held`` (-1 for none)."""
    return spaces.Dict(
        {
            "position": spaces.Box(-np.inf, np.inf, (3,), np.float64),
            "yaw": spaces.Box(-np.pi, np.pi, (1,), np.float64),
            "held": spaces.Discrete(nodes + 1, start=-1),
        }
    )


def rope_space(models: list[Any], nodes: int, dim: int) -> spaces.Space:
    """The space the observation `models` (one per swept setting) declare for a rope of
    `nodes` nodes in `dim` dimensions (their `space` hook); ValueError unless it is one."""
    declared = [hook(model, "space", ObservationDefaults)(nodes, dim) for model in models]
    for model, space in zip(models, declared, strict=True):
        if space != declared[0]:
            raise ValueError(
                "Expected every swept observation setting to give one Gymnasium space, got "
                f"{declared[0]} for {models[0]} and {space} for {model}."
            )
    return declared[0]


def observation_space(rope: spaces.Space, nodes: int, steps: int) -> spaces.Dict:
    """The observation: the ``rope`` as the observation model sees it, the ``grippers`` by
    arm (`gripper_space`), the demonstration's ``step`` under way (of `steps`; `steps` once
    all are done) and whether it has begun (``in_step``)."""
    grippers = spaces.Dict({arm: gripper_space(nodes) for arm in ARMS})
    return spaces.Dict(
        {
            "rope": rope,
            "grippers": grippers,
            "step": spaces.Discrete(steps + 1),
            "in_step": spaces.Discrete(2),
        }
    )


@dataclass(frozen=True)
class ArmCommand:
    """What an action asks of one arm.

    Attributes
    ----------
    position : (3,) array
        The TCP's next waypoint (world frame, m); read at a step's waypoints.
    yaw : float
        The gripper's yaw there, or as it grasps at a step's first action (rad).
    grasp : int or None
        The node it grasps at a step's first action.
    release : bool
        Whether it lets go first, at a step's first action.
    """

    position: np.ndarray
    yaw: float
    grasp: int | None = None
    release: bool = False


@dataclass(frozen=True)
class Command:
    """An action decoded: the free arm's command, and whether its waypoint ends the step."""

    free: ArmCommand
    end_step: bool = False


# -- the environment ----------------------------------------------------------------------


class RopeEnv(gymnasium.Env):
    """One of the config's trials per episode, the free gripper driven one grasp or waypoint
    per action (see the module's docstring, and docs/gym.md for the spaces and the reward).

    Parameters
    ----------
    config : BenchConfig, str or Path
        The config whose task, states, observation, registration (for the scores) and
        simulation the environment runs: a shipped config's name ("paper", "wind", ...).
    method : str
        The `method` column of the rows (a policy's name).
    max_actions : int, optional
        Actions before the episode is truncated (and scored); default 5 times the
        demonstration's actions, the ids' ``max_episode_steps``. Gymnasium's time limit does
        not score: with ``gymnasium.make(id, max_episode_steps=N)`` pass ``max_actions=N``.
    shaping : float
        Weight of the shaped reward (0: the terminal reward alone).
    penalty : float
        Subtracted from the reward for each clipped waypoint and each refused grasp.
    lenient : bool
        Clip and refuse as above (True), or end the trial as the sweep does (False: an
        unreachable waypoint, a grasp of a held node).
    demos : str or Path, optional
        A run's demonstrations folder (OUT/demos) to read the demonstration from (or record
        it into); default recorded once per process.
    render_mode : {None, "rgb_array"}
        "rgb_array": `render` returns a view from above of the rope (240, 320, 3).

    Attributes
    ----------
    trial : records.Trial
        The episode's trial.
    observed : records.Observed
        The latest observation and the truth behind it.
    outcome : trial.TrialOutcome or None
        The episode's row, observations, steps and execution once it has ended.
    max_actions : int
        Actions before the episode is truncated.
    rope_space : gymnasium.spaces.Space
        The observation model's space (the observation's ``rope``).
    workspace : Workspace
        The free gripper's in the episode's trial.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: BenchConfig | str | Path = "paper",
        method: str = POLICY,
        max_actions: int | None = None,
        shaping: float = 1.0,
        penalty: float = 1.0,
        lenient: bool = True,
        demos: str | Path | None = None,
        render_mode: str | None = None,
    ):
        self.config = _config(config)
        load_plugins(self.config.plugins)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"Expected `render_mode` None or 'rgb_array', got {render_mode!r}.")
        for name, value in (("shaping", shaping), ("penalty", penalty)):
            if not np.isfinite(value):
                raise ValueError(f"Expected `{name}` to be a finite number, got {value!r}.")
        if max_actions is not None and not _positive_int(max_actions):
            raise ValueError(f"Expected `max_actions` an integer >= 1, got {max_actions!r}.")
        self.render_mode, self.method = render_mode, method
        self.shaping, self.penalty, self.lenient = float(shaping), float(penalty), bool(lenient)
        self.task = TASKS.get(self.config.task)
        simulation = self.config.simulation
        if demos is None:
            self.demo = _recorded(self.config.task, self.config.demo_frames, simulation)
        else:
            self.demo = load_or_record(
                Path(demos), self.config.task, self.config.demo_frames, simulation
            )
        _check_root_grasps(self.demo)
        self.max_actions = default_max_actions(self.demo) if max_actions is None else max_actions
        self.trial_ids = self.config.trial_ids()
        indices = sorted({trial_id % len(self.config.states) for trial_id in self.trial_ids})
        states = [self.config.states[index] for index in indices]
        rope = simulation.rope
        self.nodes = rope.segments + 1
        self.dim = states[0].nodes(rope.length_m, rope.segments).shape[1]
        size = len(self.config.states)
        self.observation_models = [
            self.config.trial(k * size).observation for k in range(len(self.config.settings))
        ]
        self.rope_space = rope_space(self.observation_models, self.nodes, self.dim)
        steps = len(self.demo.steps)
        self.observation_space = observation_space(self.rope_space, self.nodes, steps)
        self.root_poses = [state.root_pose for state in states]  # of the trials it runs
        positions = position_space(self.root_poses, simulation)
        self.action_space = action_space(positions, self.nodes)
        self.scene = Scene(simulation)
        self.outcome: TrialOutcome | None = None
        self._run: Run | None = None
        self._step_open = False

    @property
    def in_step(self) -> bool:
        """Whether a step has begun: the next action is one of its waypoints."""
        return self._step_open

    # -- the episode -----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict]:
        """Place a test state: ``options={"state": trial_id}`` (a trial id of the config, or
        one of its task's states), else one of the config's trials drawn by the seeded
        generator. The rope settles as it does before a sweep's first step. Raises
        `camera.Unobserved` where a camera sees none of the rope (the sweep's row is
        then `unobserved`)."""
        super().reset(seed=seed)
        trial_id = self._trial_id(dict(options or {}))
        self.trial = trial = self.config.trial(trial_id)
        rope = trial.simulation.rope
        nodes = trial.state.nodes(rope.length_m, rope.segments)
        self.recorder = TrialRecorder(trial, self.demo, self.method, registration_s=None)
        self.observed = first_observation(trial, nodes, self.scene)
        fixtures = self.task.fixtures(nodes, trial.simulation)
        self._run = Run.start(self.scene, nodes, trial.state.root_pose, fixtures)
        self.workspace = Workspace.of(trial.state.root_pose, trial.simulation)
        self.outcome = None
        self._failed_in_planning = self._truncated = self._step_open = False
        self._steps_done, self._frame, self._actions, self._penalty = 0, 0, 0, 0.0
        self._path: list[np.ndarray] = []
        self._yaws: list[float] = []
        self._potential = self._shape_potential()
        return self._observation(), self._info()

    def step(self, action: Mapping[str, Any]) -> tuple[dict[str, Any], float, bool, bool, dict]:
        """Begin a step (at its first action) or reach the action's waypoint, and end the step
        where the action says so."""
        self._require_episode("step")
        return self.perform(self._decoded(action))

    def perform(self, command: Command) -> tuple[dict[str, Any], float, bool, bool, dict]:
        """`step` of a decoded action (the v0 interface sends its commands here)."""
        self._require_episode("perform")
        self._actions += 1
        if self._step_open:
            self._waypoint(command)
        else:
            self._begin(command)
        if self.outcome is None and self._actions >= self.max_actions:
            self._truncate()
        return self._transition()

    def truncate(self) -> tuple[dict[str, Any], float, bool, bool, dict]:
        """End the episode now as its limit does (the open step ends, the trial is scored,
        ``truncated``); the transition, as `step` returns it."""
        self._require_episode("truncate")
        self._truncate()
        return self._transition()

    def abort(self, message: str) -> tuple[dict[str, Any], float, bool, bool, dict]:
        """End the episode as a trial whose step could not be planned (status `error`, with
        `message`); the transition, as `step` returns it."""
        self._require_episode("abort")
        self._fail(Status.ERROR, message)
        return self._transition()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from tsmrpm_bench.sim.render import root_view_target, snapshot

        if self._run is None:
            raise RuntimeError("Expected `reset` before `render`.")
        rope = self.trial.simulation.rope
        target = root_view_target(self.trial.state.root_pose, rope.length_m)
        return snapshot(self.scene.client, target, distance=2.25 * rope.length_m)

    def close(self) -> None:
        self.scene.close()

    def row(self, plans: tuple[Step, ...] | None = None) -> Row:
        """The ended episode's row; `plans` are the steps a policy that plans ahead (as the
        transfer methods do) meant, waypoints it did not reach included (default: the steps
        as the actions sent them), which the planned scores measure."""
        if self.outcome is None:
            raise RuntimeError("Expected an ended episode: its row is made at its end.")
        if plans is None:
            return self.outcome.row
        recorder = TrialRecorder(self.trial, self.demo, self.method, registration_s=None)
        recorder.observed, recorder.plans = list(self.recorder.observed), list(plans)
        status = Status(self.outcome.row["status"])
        if self.outcome.execution is None:
            return recorder.failed(status, self.outcome.row["error"], None).row
        if status in (Status.UNPLANNABLE, Status.ERROR) and self._failed_in_planning:
            return recorder.failed(status, self.outcome.row["error"], self._run).row
        return recorder.finish(self.outcome.execution).row

    # -- an action's parts -------------------------------------------------------------------

    def _begin(self, command: Command) -> None:
        """Begin the demonstration's next step: the free arm's release and grasp as the
        command asks, the root arm's as the demonstration's; the rope settles."""
        assert self._run is not None
        step = self._step_of(command.free)
        self.recorder.observed.append(self.observed)
        self.recorder.plans.append(step)
        self._step_open, self._frame, self._path, self._yaws = True, 0, [], []
        if problem := held_twice(step, self._run):
            return self._fail(Status.UNPLANNABLE, problem)
        if (ended := self._run.begin_step(step)) is not None:
            return self._finish(ended)
        self._observe()

    def _step_of(self, free: ArmCommand) -> Step:
        """The step a command begins: the demonstration's step's releases and grasps by the
        root arm, the command's by the free arm, in the demonstration's order. Where lenient,
        a grasp of a node the other arm holds, or out of the workspace, is left out (and
        penalised)."""
        assert self._run is not None
        index = self._steps_done
        shown = self.demo.steps[index].step if index < len(self.demo.steps) else Step()
        releases = [arm for arm in shown.releases if arm != "free" or free.release]
        if free.release and "free" not in releases:
            releases.append("free")
        root_yaw = self.trial.state.root_pose[2]
        grasps = []
        for made in shown.grasps:
            if made.arm != "free":
                grasps.append(Grasp(made.arm, made.node, root_yaw, made.rigid))
            elif free.grasp is not None:
                grasps.append(Grasp("free", free.grasp, free.yaw, made.rigid))
        if free.grasp is not None and all(made.arm != "free" for made in shown.grasps):
            grasps.append(Grasp("free", free.grasp, free.yaw))
        nodes = self._run.nodes()
        # Until the step's first waypoint, its motion is the gripper staying where it grasps.
        start = self.scene.free_arm.tcp_position() if free.grasp is None else nodes[free.grasp]
        motion = Motion("free", start[None], np.array([free.yaw]))
        step = Step(tuple(releases), tuple(grasps), (motion,))
        if self.lenient and free.grasp is not None and self._refused(step, nodes[free.grasp]):
            self._penalty += self.penalty
            kept = tuple(grasp for grasp in grasps if grasp.arm != "free")
            step = Step(tuple(releases), kept, (motion,))
        return step

    def _refused(self, step: Step, node: np.ndarray) -> bool:
        """Whether the free arm's grasp of `step` is left out: the other arm holds its node
        (or grasps it too), or the node at `node` (3,) lies out of the workspace."""
        return bool(held_twice(step, self._run)) or not self.workspace.contains(node)

    def _waypoint(self, command: Command) -> None:
        """Reach the command's waypoint (clipped to the workspace where lenient); the step
        ends there where the command says so or the rope severed."""
        assert self._run is not None
        target, yaw = command.free.position, command.free.yaw
        if self.lenient:
            clipped = self.workspace.clip(target)
            if not np.array_equal(clipped, target):
                self._penalty += self.penalty
                target = clipped
        self._path.append(target)
        self._yaws.append(yaw)
        self._sent()
        ended = self._run.reach(self._frame, [target], [yaw])
        self._frame += 1
        if ended is not None:
            return self._finish(ended)
        if self._run.severed or command.end_step:
            return self._end_step()
        self._observe(self._frame)

    def _end_step(self) -> None:
        """The rope settles; the episode ends after the demonstration's last step (or a
        severed rope), else the rope is observed for the next."""
        assert self._run is not None
        ended = self._run.end_step(self._frame - 1)
        self._step_open, self._steps_done = False, self._steps_done + 1
        if ended is None and self._steps_done < len(self.demo.steps):
            return self._observe()
        self._finish(ended or self._run.result())

    def _truncate(self) -> None:
        assert self._run is not None
        ended = None
        if self._step_open:
            ended = self._run.end_step(max(self._frame - 1, 0))
            self._step_open, self._steps_done = False, self._steps_done + 1
        self._truncated = ended is None  # else the run itself ended (severed, the physics)
        self._finish(ended or self._run.result())

    def _observe(self, frame: int = 0) -> None:
        """Observe the rope as the sweep does (`trial.observe`): between steps with the step's
        draws, after a step's `frame`-th waypoint with that frame's."""
        assert self._run is not None
        nodes = self._run.nodes()[:, : self.dim]
        try:
            self.observed = observe(self.trial, nodes, self._steps_done, frame, scene=self.scene)
        except Unobserved as error:
            self._fail(Status.UNOBSERVED, str(error))

    def _sent(self) -> None:
        """The current step as sent so far (the scores' plan)."""
        last = self.recorder.plans[-1]
        motion = Motion("free", np.array(self._path), np.array(self._yaws))
        self.recorder.plans[-1] = Step(last.releases, last.grasps, (motion,))

    def _finish(self, execution) -> None:
        self.outcome = self.recorder.finish(execution)

    def _fail(self, status: Status, message: str) -> None:
        assert self._run is not None
        run = self._run if self._run.step_index >= 0 else None
        self.outcome = self.recorder.failed(status, message, run)
        self._failed_in_planning = True

    # -- what an action returns ---------------------------------------------------------------

    def _transition(self) -> tuple[dict[str, Any], float, bool, bool, dict]:
        """The action's observation, reward (the penalties, the shaped term, and at the end
        the task's), terminated, truncated and info."""
        reward, self._penalty = -self._penalty, 0.0
        ended = self.outcome is not None
        if self.outcome is not None:
            reward += float(hook(self.task, "reward", RopeTask)(self.outcome.row))
        potential = self._shape_potential()
        reward += self.shaping * (potential - self._potential)
        self._potential = potential
        terminated, truncated = ended and not self._truncated, ended and self._truncated
        return self._observation(), float(reward), terminated, truncated, self._info()

    def _shape_potential(self) -> float:
        """Minus the mean distance (cm) of the rope's nodes from the demonstration's final
        ones, in the root's frame on the table."""
        assert self._run is not None
        nodes = to_root_frame(self._run.nodes(), self.trial.state.root_pose)[:, :2]
        shown = self.demo.final_nodes[:, :2]
        return -100.0 * float(np.linalg.norm(nodes - shown, axis=1).mean())

    def _observation(self) -> dict[str, Any]:
        encode = hook(self.trial.observation, "encode", ObservationDefaults)
        return {
            "rope": encode(self.observed, self.nodes),
            "grippers": {arm: self._gripper(arm) for arm in ARMS},
            "step": np.int64(self._steps_done),
            "in_step": np.int64(self._step_open),
        }

    def _gripper(self, arm: str) -> dict[str, Any]:
        assert self._run is not None
        position, rotation = self._run.arm(arm).tcp_pose()
        yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
        held = self._run.held_nodes().get(arm, -1)
        return {"position": position.astype(np.float64), "yaw": np.array([yaw]), "held": held}

    def _info(self) -> dict[str, Any]:
        """The columns that name the trial and the simulation's steps so far, of one type each
        (so that vectors of environments stack them); at the end the ``row`` too."""
        assert self._run is not None
        info = {name: _plain(value) for name, value in self.recorder.base.items()}
        info.update(method=self.method, sim_steps=len(self._run.distances))
        if self.outcome is not None:
            info["row"] = self.outcome.row
        return info

    # -- checks ------------------------------------------------------------------------------

    def _require_episode(self, call: str) -> None:
        if self._run is None or self.outcome is not None:
            raise RuntimeError(f"Expected `reset` before `{call}` (the episode has ended).")

    def _trial_id(self, options: dict[str, Any]) -> int:
        unknown = sorted(set(options) - {"state"})
        if unknown:
            raise ValueError(f"Expected `options` with the key 'state' only, got {unknown}.")
        state = options.get("state")
        if state is None:
            return int(self.trial_ids[int(self.np_random.integers(len(self.trial_ids)))])
        if isinstance(state, int | np.integer) and not isinstance(state, bool):
            if not 0 <= state < self.config.trial_count():
                raise ValueError(
                    f"Expected options['state'] a trial id in [0, {self.config.trial_count()}), "
                    f"got {state}."
                )
            return int(state)
        for index, candidate in enumerate(self.config.states):
            if candidate == state:
                return index
        raise ValueError(
            f"Expected options['state'] a trial id or one of the config's states, got {state!r}."
        )

    def _decoded(self, action: Any) -> Command:
        if not (isinstance(action, Mapping) and self.action_space.contains(action)):
            raise ValueError(f"Expected `action` in the action space {self.action_space}, got "
                             f"{action!r}.")  # fmt: skip
        free = action["free"]
        grasp = int(free["grasp"])
        arm = ArmCommand(
            position=np.array(free["position"], dtype=np.float64),
            yaw=float(np.asarray(free["yaw"], dtype=np.float64)[0]),
            grasp=grasp if grasp >= 0 else None,
            release=bool(free["release"]),
        )
        return Command(arm, end_step=bool(action["end_step"]))


def default_max_actions(demo: Demonstration) -> int:
    """5 times the demonstration's actions: its waypoints, and the action that begins each of
    its steps."""
    return 5 * sum(step.step.frames + 1 for step in demo.steps)


def _positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def _plain(value: Any) -> Any:
    """A row's cell as info holds it: NaN (not measured) as None, a status as its text."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return str(value) if isinstance(value, Status) else value


def _check_root_grasps(demo: Demonstration) -> None:
    for step in demo.steps:
        for grasp in step.step.grasps:
            if grasp.arm != "free" and grasp.node != 0:
                raise ValueError(
                    f"Expected the {demo.task} demonstration's root arm to grasp the root: the "
                    f"environments drive the free arm alone, and it grasps node {grasp.node}."
                )


# -- version 0's interface (deprecated) ---------------------------------------------------------


class LegacyInterface(gymnasium.Wrapper):
    """Version 0's interface over a `RopeEnv` (the ``-v0`` ids; deprecated, removed in 0.8):
    one Box action of `ACTION_FIELDS` bounded by the free arm's reach, whose first action of a
    step both grasps and reaches its waypoint; the rope's observation alone (a Box where no
    swept setting drops a node); a limit of `max_waypoints` waypoints (default 5 times the
    demonstration's). Run it under the sweep's rules (``lenient=False``), as version 0 did."""

    def __init__(self, env: RopeEnv, max_waypoints: int | None = None):
        super().__init__(env)
        self.rope_env = env
        frames = sum(step.step.frames for step in env.demo.steps)
        self.max_waypoints = 5 * frames if max_waypoints is None else max_waypoints
        if not _positive_int(self.max_waypoints):
            raise ValueError(f"Expected `max_waypoints` an integer >= 1, got {max_waypoints!r}.")
        self.action_space = reach_box(env.root_poses, env.config.simulation)
        rope = env.rope_space
        # Version 0 observed the nodes as a Box where no swept setting drops one.
        drops = [getattr(model, "drop_fraction", None) for model in env.observation_models]
        self._points_only = (
            isinstance(rope, spaces.Dict)
            and set(rope.spaces) == {"points", "seen"}
            and all(drop == 0 for drop in drops)
        )
        self.observation_space = rope
        if isinstance(rope, spaces.Dict) and self._points_only:
            self.observation_space = rope["points"]
        self._waypoints = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.rope_env.reset(seed=seed, options=options)
        self._waypoints = 0
        return self._rope(observation), info

    def _step(self, action):
        fields = self._checked(action)
        env = self.rope_env
        free = ArmCommand(fields[:3].copy(), float(fields[3]))
        reward = 0.0
        if not env.in_step:
            grasp = int(round(fields[4])) if fields[4] >= -0.5 else None
            begin = ArmCommand(free.position, free.yaw, grasp, bool(fields[5] >= 0.5))
            observation, reward, terminated, truncated, info = env.perform(Command(begin))
            if terminated or truncated:
                return self._rope(observation), reward, terminated, truncated, info
        self._waypoints += 1
        transition = env.perform(Command(free, end_step=bool(fields[6] >= 0.5)))
        observation, gained, terminated, truncated, info = transition
        reward += gained
        if not (terminated or truncated) and self._waypoints >= self.max_waypoints:
            observation, gained, terminated, truncated, info = env.truncate()
            reward += gained
        return self._rope(observation), reward, terminated, truncated, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self._step(action)
        if "row" in info:  # version 0's info at the end: the row's columns, unmeasured None
            info = {name: _plain(value) for name, value in info["row"].items()}
        return observation, reward, terminated, truncated, info

    def _rope(self, observation: dict[str, Any]) -> Any:
        rope = observation["rope"]
        return rope["points"] if self._points_only else rope

    def _checked(self, action) -> np.ndarray:
        checked = np.asarray(action, dtype=np.float64)
        if checked.shape != self.action_space.shape or not self.action_space.contains(checked):
            raise ValueError(
                f"Expected `action` in the action space {self.action_space} (fields "
                f"{', '.join(ACTION_FIELDS)}), got {np.asarray(action).tolist()}."
            )
        return checked


def reach_box(root_poses: list[tuple[float, float, float]], config: SimConfig) -> spaces.Box:
    """Version 0's action space: every TCP position within the free arm's reach of its base,
    for each of the root poses, any yaw in [-MAX_YAW_RAD, MAX_YAW_RAD], a grasp in [-1, N],
    release and end_step in [0, 1]."""
    bases = np.array([Workspace.of(pose, config).base_xy for pose in root_poses])
    low_xy = bases.min(axis=0) - REACH_M
    high_xy = bases.max(axis=0) + REACH_M
    segments = config.rope.segments
    low = np.array([*low_xy, 0.0, -MAX_YAW_RAD, -1.0, 0.0, 0.0])
    high = np.array([*high_xy, SHOULDER_HEIGHT_M + REACH_M, MAX_YAW_RAD, segments, 1.0, 1.0])
    return spaces.Box(low, high, dtype=np.float64)


def legacy_env(
    config: BenchConfig | str | Path = "paper",
    max_waypoints: int | None = None,
    replaced_by: str = "tsmrpm/Straighten-v1",
    **kwargs: Any,
) -> LegacyInterface:
    """A ``-v0`` environment: `LegacyInterface` over a `RopeEnv` of `config` under the
    sweep's rules (`kwargs` as `RopeEnv` takes them), with a DeprecationWarning naming the
    id that replaces it."""
    warnings.warn(
        f"The -v0 environments are deprecated and version 0.8 removes them: use {replaced_by} "
        "(a Dict action per arm, the grippers and the step in the observation; docs/gym.md).",
        DeprecationWarning,
        stacklevel=3,  # gymnasium.make's caller
    )
    kwargs.setdefault("lenient", False)
    if max_waypoints is not None and _positive_int(max_waypoints):
        kwargs.setdefault("max_actions", 2 * max_waypoints)  # a step's first action is two
    return LegacyInterface(RopeEnv(config, **kwargs), max_waypoints)


# -- the transfer methods as policies ----------------------------------------------------------


@dataclass(frozen=True)
class PolicyEpisode:
    """A method's episode: its row (as the sweep writes it), its return, the waypoints it
    sent and its actions (the waypoints and the action beginning each step)."""

    row: Row
    reward: float
    waypoints: int
    actions: int = 0


class MethodPolicy:
    """A transfer method as a policy: at each step's start it plans the demonstration's step
    from the environment's observation, as the sweep does, and sends the plan's grasp, then
    its waypoints one per action; its episode's row is the sweep's row of that trial and
    method (timing columns apart) wherever the plan stays in the environment's workspace.

    Parameters
    ----------
    env : gymnasium.Env
        A `RopeEnv` (or one made by `gymnasium.make`).
    method : str or Method
        A method's name (with the env config's settings, as its trials have them) or object.
    """

    def __init__(self, env: gymnasium.Env, method: str | Method[Any]):
        self.env: RopeEnv = env.unwrapped  # type: ignore[assignment]
        if not isinstance(self.env, RopeEnv):
            raise TypeError(f"Expected a RopeEnv, got {type(self.env).__name__}.")
        self.chosen = method
        self.name = method if isinstance(method, str) else method.name
        self.plans: list[Step] = []
        self.registration_s = 0.0
        self._first: Observed | None = None
        self._frame = 0

    @property
    def method(self) -> Method[Any]:
        """The method with the episode's trial's settings (where it names one of the
        config's methods), else the config's."""
        if not isinstance(self.chosen, str):
            return self.chosen
        trial = getattr(self.env, "trial", None)
        if trial is not None and self.chosen in (m.name for m in trial.methods):
            return trial.method(self.chosen)
        return self.env.config.method(self.chosen)

    def reset(self) -> None:
        self.plans, self.registration_s, self._first, self._frame = [], 0.0, None, 0

    def __call__(self, observation: Any = None) -> dict[str, Any]:
        """The next action (the environment's latest observation is read from it): a new
        plan's grasp where no step has begun, else the plan's next waypoint."""
        if not self.env.in_step:
            self._plan()
        step = self.plans[-1]
        motion = step.motions[0]
        begins = not self.env.in_step
        frame = 0 if begins else self._frame
        grasp = next((g.node for g in step.grasps if g.arm == "free"), -1) if begins else -1
        action = {
            "free": {
                "position": np.array(motion.waypoints[frame], dtype=np.float64),
                "yaw": np.array([motion.yaws[frame]], dtype=np.float64),
                "grasp": np.int64(grasp),
                "release": np.int64(begins and "free" in step.releases),
            },
            "end_step": np.int64(not begins and frame == step.frames - 1),
        }
        if not self.env.action_space.contains(action):
            raise ValueError(
                f"Expected the {self.method.name} plan's waypoint {frame} in the action space "
                f"{self.env.action_space}, got {action}."
            )
        if not begins:
            self._frame += 1
        return action

    def _plan(self) -> None:
        from threadpoolctl import threadpool_limits

        env, index = self.env, len(self.plans)
        if self._first is None:
            self._first = env.observed
        once = hook(self.method, "observes_once", MethodDefaults)
        observed = self._first if once else env.observed
        with threadpool_limits(1):  # as the sweep's workers plan
            planned = make_plans((self.method,), env.demo, index, observed.observation)
        outcome = planned[self.method.name]
        if outcome.error is not None:
            raise outcome.error
        assert outcome.plan is not None
        self.registration_s += outcome.registration_s
        step = resolve(outcome.plan, observed, env.trial.simulation.rope.segments)
        if step.motions[0].arm != "free" or len(step.motions) != 1:
            raise ValueError(
                f"Expected the {self.method.name} plan to move the free arm alone: the "
                "environments drive it, and the root arm as the demonstration does."
            )
        self.plans.append(step)
        self._frame = 0

    def episode(self, options: Mapping[str, Any] | None = None) -> PolicyEpisode:
        """Reset the environment (``options`` as `reset` takes them) and run the method's
        plan to the episode's end; its row, with the planning time and the episode's wall
        time in the timing columns."""
        from threadpoolctl import threadpool_limits

        started = time.perf_counter()
        try:
            self.env.reset(options=dict(options or {}))
        except Unobserved as error:  # the sweep's row: unobserved, nothing planned
            row = self.env.recorder.row(status=Status.UNOBSERVED, error=str(error))
            return PolicyEpisode(row.replace(wall_s=time.perf_counter() - started), 0.0, 0)
        self.reset()
        total, waypoints, actions, done = 0.0, 0, 0, False
        with threadpool_limits(1):  # the scores' registrations as in the sweep's workers
            while not done:
                waypoint = self.env.in_step
                try:
                    action = self()
                except Exception as error:  # noqa: BLE001 - a failed plan is a row
                    _, reward, terminated, truncated, _ = self.env.abort(error_message(error))
                else:
                    _, reward, terminated, truncated, _ = self.env.step(action)
                    waypoints, actions = waypoints + waypoint, actions + 1
                total += reward
                done = terminated or truncated
        row = self.env.row(tuple(self.plans)).replace(
            method=self.name,
            registration_s=self.registration_s,
            wall_s=time.perf_counter() - started,
        )
        return PolicyEpisode(row, total, waypoints, actions)


def register() -> None:
    """Register the environments' ids with Gymnasium (importing this module does)."""
    for env_id, (config, max_episode_steps) in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                "tsmrpm_bench.envs:RopeEnv",
                kwargs={"config": config},
                max_episode_steps=max_episode_steps,
            )
    for env_id, replaced_by in LEGACY_ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            config = ENVIRONMENTS[replaced_by][0]
            kwargs = {"config": config, "replaced_by": replaced_by}
            gymnasium.register(env_id, "tsmrpm_bench.envs:legacy_env", kwargs=kwargs)


register()
