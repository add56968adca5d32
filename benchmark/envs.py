"""Gymnasium environments of the rope tasks: the benchmark's scene, observation and scores, one
waypoint of the free gripper per action.

Importing this module registers ``tsmrpm/Straighten-v0`` (the paper config's task and states),
``tsmrpm/Wind-v0`` (the wind config's) and ``tsmrpm/Loop-v0`` (the loop config's, observed in
3D); ``gymnasium.make(id, config=...)`` takes any
other config (a shipped config's name, a path, or a `config.BenchConfig`).

An episode is one trial of the config, run through the sweep's own code paths: the trial
record and its observation (`trial.observe`), the IK tracking of `sim.execute.Run`
one waypoint at a time, and the task's scores (`trial.TrialRecorder`), so that its row
is the sweep's row of the same plan (`MethodPolicy` shows it for the transfer methods).

The action (`ACTION_FIELDS`, a Box bounded by the free arm's reach) is the free
gripper's next TCP position and yaw, with a step's grasp, release and end. A *step* is a step
of the task's demonstration: its first action lets go (``release`` >= 0.5) and grasps a rope
node (``grasp`` rounded, -1 for none; read only at a step's first action) while the root arm
does what the demonstration's root arm does; the rope settles, and then every action is one
waypoint. An action with ``end_step`` >= 0.5 ends its step once the waypoint is reached: the
rope settles and is observed as the sweep observes it before the next step. Ending the task's
last step completes the episode (``terminated``), as does a severed rope or a failed step
(unreachable, a grasp of the node the other arm holds, the physics); ``truncated`` comes at
`max_waypoints` waypoints, and the trial is scored there too.

The reward is the task's `reward` of the row's scores at the episode's end (for the paper's
scores: minus the distortion in 1e-5 m^2 and penalties, `tasks.PaperScores.reward`),
plus at every step a shaped term, potential-based (Ng et al., 1999), so that it leaves the
best policies unchanged: `shaping` times the change of
``-100 * mean_i |node_i - demonstrated_i|``, the mean distance in cm of the rope's nodes
from the demonstration's final ones, in the root's frame on the table.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from tsmrpm_bench.camera import CameraObservation, Unobserved
from tsmrpm_bench.config import BenchConfig, load_config
from tsmrpm_bench.demonstration import load_or_record, record
from tsmrpm_bench.methods import Method, make_plans
from tsmrpm_bench.plugins import load_plugins
from tsmrpm_bench.records import (
    Demonstration,
    NodeObservation,
    Observed,
    Row,
    Status,
    error_message,
)
from tsmrpm_bench.sim.arm import REACH_M, SHOULDER_HEIGHT_M
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.sim.records import Grasp, Motion, Step, root_frame
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.tasks import TASKS, to_root_frame
from tsmrpm_bench.trial import (
    TrialOutcome,
    TrialRecorder,
    first_observation,
    held_twice,
    observe,
    resolve,
)

ACTION_FIELDS = ("x_m", "y_m", "z_m", "yaw_rad", "grasp", "release", "end_step")
ENVIRONMENTS = {
    "tsmrpm/Straighten-v0": "paper",
    "tsmrpm/Wind-v0": "wind",
    "tsmrpm/Loop-v0": "loop",
}
MAX_YAW_RAD = 2 * np.pi  # the methods' yaws are unwrapped: a turn either way from 0
POLICY = "policy"  # the `method` column of a policy's rows
MAX_CLOUD_POINTS = 1024  # a camera's cloud in the observation (320 x 240 sees about 200)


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


def observation_space(models: list[Any], nodes: int, dim: int) -> spaces.Space:
    """The space of the observations of a rope of `nodes` nodes in `dim` dimensions by the
    config's observation `models` (one per swept setting): the observed nodes (nodes, dim),
    root first; where a setting drops nodes a Dict of
    ``points`` (zero where dropped) and ``seen`` (1 where observed). A camera's is a Dict of
    ``cloud`` (MAX_CLOUD_POINTS, dim: the root, then the cloud, zero beyond it; a larger
    cloud is subsampled evenly), ``seen`` (1 where ``cloud`` holds a point), ``rope`` (the
    rope traced in it, nodes x dim; zero where tracing failed) and ``traced``."""
    if all(isinstance(model, CameraObservation) for model in models):
        return spaces.Dict(
            {
                "cloud": spaces.Box(-np.inf, np.inf, (MAX_CLOUD_POINTS, dim), np.float64),
                "seen": spaces.MultiBinary(MAX_CLOUD_POINTS),
                "rope": spaces.Box(-np.inf, np.inf, (nodes, dim), np.float64),
                "traced": spaces.MultiBinary(1),
            }
        )
    if not all(isinstance(model, NodeObservation) for model in models):
        names = sorted({type(model).__name__ for model in models})
        raise ValueError(
            f"Expected the node or the camera observation, got {', '.join(names)}: it has no "
            "Gymnasium observation space yet."
        )
    points = spaces.Box(-np.inf, np.inf, (nodes, dim), np.float64)
    if all(model.drop_fraction == 0 for model in models):
        return points
    return spaces.Dict({"points": points, "seen": spaces.MultiBinary(nodes)})


def _camera_observation(observation, segments: int) -> dict[str, np.ndarray]:
    """A camera's observation as its space holds it (see `observation_space`)."""
    points = observation.points
    if len(points) > MAX_CLOUD_POINTS:  # the root, then the cloud evenly subsampled
        kept = np.linspace(1, len(points) - 1, MAX_CLOUD_POINTS - 1).round().astype(int)
        points = points[np.concatenate([[0], kept])]
    cloud = np.zeros((MAX_CLOUD_POINTS, points.shape[1]))
    cloud[: len(points)] = points
    seen = np.zeros(MAX_CLOUD_POINTS, dtype=np.int8)
    seen[: len(points)] = 1
    traced = observation.rope is not None or observation.ordered
    rope = np.zeros((segments + 1, points.shape[1]))
    if traced:
        rope[:] = observation.rope if observation.rope is not None else observation.points
    return {"cloud": cloud, "seen": seen, "rope": rope, "traced": np.array([traced], np.int8)}


def reach_box(root_poses: list[tuple[float, float, float]], config: SimConfig) -> spaces.Box:
    """The action space: every TCP position within the free arm's reach of its base, for
    each of the root poses (the arms' fixture stands at the root), any yaw in
    [-MAX_YAW_RAD, MAX_YAW_RAD], a grasp in [-1, N], release and end_step in [0, 1]."""
    bases = []
    for pose in root_poses:
        origin, rotation = root_frame(pose)
        bases.append(origin + rotation @ np.asarray(config.free_arm_base[:2]))
    low_xy = np.min(bases, axis=0) - REACH_M
    high_xy = np.max(bases, axis=0) + REACH_M
    segments = config.rope.segments
    low = np.array([*low_xy, 0.0, -MAX_YAW_RAD, -1.0, 0.0, 0.0])
    high = np.array([*high_xy, SHOULDER_HEIGHT_M + REACH_M, MAX_YAW_RAD, segments, 1.0, 1.0])
    return spaces.Box(low, high, dtype=np.float64)


class RopeEnv(gymnasium.Env):
    """One of the config's trials per episode, the free gripper driven one waypoint per
    action (see the module's docstring for the action, the steps and the reward).

    Parameters
    ----------
    config : BenchConfig, str or Path
        The config whose task, states, observation, registration (for the scores) and
        simulation the environment runs: a shipped config's name ("paper", "wind", ...).
    method : str
        The `method` column of the rows (a policy's name).
    max_waypoints : int, optional
        Waypoints before the episode is truncated (default 5 times the demonstration's).
    shaping : float
        Weight of the shaped reward (0: the terminal reward alone).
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
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: BenchConfig | str | Path = "paper",
        method: str = POLICY,
        max_waypoints: int | None = None,
        shaping: float = 1.0,
        demos: str | Path | None = None,
        render_mode: str | None = None,
    ):
        self.config = _config(config)
        load_plugins(self.config.plugins)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"Expected `render_mode` None or 'rgb_array', got {render_mode!r}.")
        if not np.isfinite(shaping):
            raise ValueError(f"Expected `shaping` to be a finite number, got {shaping!r}.")
        self.render_mode, self.method, self.shaping = render_mode, method, float(shaping)
        self.task = TASKS.get(self.config.task)
        simulation = self.config.simulation
        if demos is None:
            self.demo = _recorded(self.config.task, self.config.demo_frames, simulation)
        else:
            self.demo = load_or_record(
                Path(demos), self.config.task, self.config.demo_frames, simulation
            )
        _check_root_grasps(self.demo)
        frames = sum(step.step.frames for step in self.demo.steps)
        self.max_waypoints = 5 * frames if max_waypoints is None else max_waypoints
        if isinstance(self.max_waypoints, bool) or not (
            isinstance(self.max_waypoints, int) and self.max_waypoints >= 1
        ):
            raise ValueError(f"Expected `max_waypoints` an integer >= 1, got {max_waypoints!r}.")
        self.trial_ids = self.config.trial_ids()
        indices = sorted({trial_id % len(self.config.states) for trial_id in self.trial_ids})
        states = [self.config.states[index] for index in indices]
        rope = simulation.rope
        self.dim = states[0].nodes(rope.length_m, rope.segments).shape[1]
        size = len(self.config.states)
        models = [self.config.trial(k * size).observation for k in range(len(self.config.settings))]
        self.observation_space = observation_space(models, rope.segments + 1, self.dim)
        self.action_space = reach_box([state.root_pose for state in states], simulation)
        self.scene = Scene(simulation)
        self.outcome: TrialOutcome | None = None
        self._run: Run | None = None

    # -- the episode -----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict]:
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
        self.outcome = None
        self._failed_in_planning = False
        self._step_open, self._steps_done, self._frame, self._waypoints = False, 0, 0, 0
        self._path: list[np.ndarray] = []
        self._yaws: list[float] = []
        self._potential = self._shape_potential()
        return self._observation(), self._info()

    def step(self, action) -> tuple[Any, float, bool, bool, dict]:
        """Reach the action's waypoint (after its step's release, grasp and settling, at a
        step's first action), and end the step where it says so."""
        if self._run is None or self.outcome is not None:
            raise RuntimeError("Expected `reset` before `step` (the episode has ended).")
        action = self._checked(action)
        run = self._run
        target, yaw = action[:3].copy(), float(action[3])
        ended = None
        if not self._step_open:
            grasp = int(round(action[4])) if action[4] >= -0.5 else None
            step = self._begin(target, yaw, grasp, bool(action[5] >= 0.5))
            if problem := held_twice(step, run):
                return self._failed(Status.UNPLANNABLE, problem)
            ended = run.begin_step(step)
        if ended is None:
            self._path.append(target)
            self._yaws.append(yaw)
            self._sent()
            ended = run.reach(self._frame, [target], [yaw])
            self._frame += 1
            self._waypoints += 1
        limit = ended is None and self._waypoints >= self.max_waypoints
        if ended is None and (run.severed or action[6] >= 0.5 or limit):
            ended = run.end_step(self._frame - 1)
            self._step_open, self._steps_done = False, self._steps_done + 1
            completed = action[6] >= 0.5 and self._steps_done >= len(self.demo.steps)
            if ended is None and not (completed or limit):
                nodes = run.nodes()[:, : self.dim]
                try:
                    self.observed = observe(self.trial, nodes, self._steps_done, scene=self.scene)
                except Unobserved as error:
                    return self._failed(Status.UNOBSERVED, str(error))
                return self._transition(0.0, False, False)
            truncated = ended is None and not completed  # neither severed nor done: the limit
            ended = ended or run.result()
            self.outcome = self.recorder.finish(ended)
            return self._transition(self._final_reward(), not truncated, truncated)
        if ended is not None:
            self.outcome = self.recorder.finish(ended)
            return self._transition(self._final_reward(), True, False)
        nodes = run.nodes()[:, : self.dim]
        try:
            self.observed = observe(
                self.trial, nodes, self._steps_done, self._frame, scene=self.scene
            )
        except Unobserved as error:
            return self._failed(Status.UNOBSERVED, str(error))
        return self._transition(0.0, False, False)

    def abort(self, message: str) -> tuple[Any, float, bool, bool, dict]:
        """End the episode as a trial whose step could not be planned (status `error`, with
        `message`); the transition, as `step` returns it."""
        if self._run is None or self.outcome is not None:
            raise RuntimeError("Expected `reset` before `abort` (the episode has ended).")
        return self._failed(Status.ERROR, message)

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
        if self.outcome.execution is None:
            status = Status(self.outcome.row["status"])
            return recorder.failed(status, self.outcome.row["error"], None).row
        status = Status(self.outcome.row["status"])
        if status in (Status.UNPLANNABLE, Status.ERROR) and self._failed_in_planning:
            return recorder.failed(status, self.outcome.row["error"], self._run).row
        return recorder.finish(self.outcome.execution).row

    # -- its parts ---------------------------------------------------------------------------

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

    def _checked(self, action) -> np.ndarray:
        checked = np.asarray(action, dtype=np.float64)
        if checked.shape != self.action_space.shape or not self.action_space.contains(checked):
            raise ValueError(
                f"Expected `action` in the action space {self.action_space} (fields "
                f"{', '.join(ACTION_FIELDS)}), got {np.asarray(action).tolist()}."
            )
        return checked

    def _begin(self, target: np.ndarray, yaw: float, grasp: int | None, release: bool) -> Step:
        """The step the action starts: the demonstration's step's releases and grasps by the
        root arm, the action's by the free arm, in the demonstration's order."""
        index = self._steps_done
        shown = self.demo.steps[index].step if index < len(self.demo.steps) else Step()
        releases = [arm for arm in shown.releases if arm != "free" or release]
        if release and "free" not in releases:
            releases.append("free")
        root_yaw = self.trial.state.root_pose[2]
        grasps = []
        for made in shown.grasps:
            if made.arm != "free":
                grasps.append(Grasp(made.arm, made.node, root_yaw, made.rigid))
            elif grasp is not None:
                grasps.append(Grasp("free", grasp, yaw, made.rigid))
        if grasp is not None and all(made.arm != "free" for made in shown.grasps):
            grasps.append(Grasp("free", grasp, yaw))
        step = Step(
            tuple(releases), tuple(grasps), (Motion("free", target[None], np.array([yaw])),)
        )
        self.recorder.observed.append(self.observed)
        self.recorder.plans.append(step)
        self._step_open, self._frame, self._path, self._yaws = True, 0, [], []
        return step

    def _sent(self) -> None:
        """The current step as sent so far (the scores' plan)."""
        last = self.recorder.plans[-1]
        motion = Motion("free", np.array(self._path), np.array(self._yaws))
        self.recorder.plans[-1] = Step(last.releases, last.grasps, (motion,))

    def _failed(self, status: Status, message: str) -> tuple[Any, float, bool, bool, dict]:
        run = self._run if self._run is not None and self._run.step_index >= 0 else None
        self.outcome = self.recorder.failed(status, message, run)
        self._failed_in_planning = True
        return self._transition(self._final_reward(), True, False)

    def _final_reward(self) -> float:
        assert self.outcome is not None
        return float(self.task.reward(self.outcome.row))

    def _transition(
        self, reward: float, terminated: bool, truncated: bool
    ) -> tuple[Any, float, bool, bool, dict]:
        potential = self._shape_potential()
        shaped = self.shaping * (potential - self._potential)
        self._potential = potential
        return self._observation(), float(reward + shaped), terminated, truncated, self._info()

    def _shape_potential(self) -> float:
        """Minus the mean distance (cm) of the rope's nodes from the demonstration's final
        ones, in the root's frame on the table."""
        assert self._run is not None
        nodes = to_root_frame(self._run.nodes(), self.trial.state.root_pose)[:, :2]
        shown = self.demo.final_nodes[:, :2]
        return -100.0 * float(np.linalg.norm(nodes - shown, axis=1).mean())

    def _observation(self) -> Any:
        observed = self.observed
        if isinstance(self.trial.observation, CameraObservation):
            return _camera_observation(observed.observation, self.trial.simulation.rope.segments)
        points = np.zeros((self.trial.simulation.rope.segments + 1, self.dim))
        points[observed.node_indices] = observed.observation.points
        if isinstance(self.observation_space, spaces.Box):
            return points
        seen = np.zeros(len(points), dtype=np.int8)
        seen[observed.node_indices] = 1
        return {"points": points, "seen": seen}

    def _info(self) -> dict[str, Any]:
        """The row's columns (unmeasured cells None): at the end all of them, before it
        those that name the trial, and the simulation's steps so far."""
        assert self._run is not None
        if self.outcome is not None:
            return {name: _plain(value) for name, value in self.outcome.row.items()}
        info = {name: _plain(value) for name, value in self.recorder.base.items()}
        info.update(method=self.method, sim_steps=len(self._run.distances))
        return info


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


# -- the transfer methods as policies ----------------------------------------------------------


@dataclass(frozen=True)
class PolicyEpisode:
    """A method's episode: its row (as the sweep writes it) and its return."""

    row: Row
    reward: float
    waypoints: int


class MethodPolicy:
    """A transfer method as a policy: at each step's start it plans the demonstration's step
    from the environment's observation, as the sweep does, and sends the plan one waypoint
    per action; its episode's row is the sweep's row of that trial and method (timing
    columns apart).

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

    def __call__(self, observation: Any = None) -> np.ndarray:
        """The next action (the environment's latest observation is read from it)."""
        env = self.env
        if self._frame == 0 or self._frame == self.plans[-1].frames:
            self._plan()
        step = self.plans[-1]
        motion = step.motions[0]
        frame, self._frame = self._frame, self._frame + 1
        grasp = next((g.node for g in step.grasps if g.arm == "free"), -1) if frame == 0 else -1
        release = float(frame == 0 and "free" in step.releases)
        last = float(frame == step.frames - 1)
        action = np.array([*motion.waypoints[frame], motion.yaws[frame], grasp, release, last])
        if not env.action_space.contains(action):
            raise ValueError(
                f"Expected the {self.method.name} plan's waypoint {frame} in the action space "
                f"{env.action_space}, got {action.tolist()}."
            )
        return action

    def _plan(self) -> None:
        from threadpoolctl import threadpool_limits

        env, index = self.env, len(self.plans)
        if self._first is None:
            self._first = env.observed
        once = self.method.observes_once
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
        total, waypoints, done = 0.0, 0, False
        with threadpool_limits(1):  # the scores' registrations as in the sweep's workers
            while not done:
                try:
                    action = self()
                except Exception as error:  # noqa: BLE001 - a failed plan is a row
                    _, reward, terminated, truncated, _ = self.env.abort(error_message(error))
                else:
                    _, reward, terminated, truncated, _ = self.env.step(action)
                    waypoints += 1
                total += reward
                done = terminated or truncated
        row = self.env.row(tuple(self.plans)).replace(
            method=self.name,
            registration_s=self.registration_s,
            wall_s=time.perf_counter() - started,
        )
        return PolicyEpisode(row, total, waypoints)


def register() -> None:
    """Register the environments' ids with Gymnasium (importing this module does)."""
    for env_id, config in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, "tsmrpm_bench.envs:RopeEnv", kwargs={"config": config})


register()
