"""`RopeEnv`: one of the config's trials per episode, run through the sweep's own trial path,
the free gripper driven one grasp or waypoint per action (see the package's docstring)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from tsmrpm_bench.camera import Unobserved
from tsmrpm_bench.config import BenchConfig, load_config
from tsmrpm_bench.demonstration import load_or_record, record
from tsmrpm_bench.engines import ENGINES, open_scene
from tsmrpm_bench.envs.spaces import (
    Workspace,
    action_space,
    observation_space,
    position_space,
    rope_space,
)
from tsmrpm_bench.plugins import load_plugins
from tsmrpm_bench.records import (
    Demonstration,
    Row,
    Status,
)
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.sim.records import ARMS, Grasp, Motion, Step
from tsmrpm_bench.tasks import configured_task, to_root_frame
from tsmrpm_bench.trial import (
    TrialOutcome,
    TrialRecorder,
    first_observation,
    held_twice,
    observe,
)

POLICY = "policy"  # the `method` column of a policy's rows


def _recorded(config: BenchConfig) -> Demonstration:
    """The config's task's demonstration, recorded once per process in a scene of its own (as a
    run records it)."""
    return _recorded_once(config.task, config.task_settings, config.demo_frames, config.simulation)


@lru_cache(maxsize=8)
def _recorded_once(task: str, settings: tuple, frames: int, simulation: SimConfig) -> Demonstration:
    with open_scene(simulation) as scene:
        return record(configured_task(task, settings), frames, scene)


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
        engine = ENGINES.get(self.config.simulation.engine)
        if render_mode is not None and not engine.renders:
            raise ValueError(
                f"Expected `render_mode` None: the {engine.name} engine's scene renders no "
                "images here."
            )
        for name, value in (("shaping", shaping), ("penalty", penalty)):
            if not np.isfinite(value):
                raise ValueError(f"Expected `{name}` to be a finite number, got {value!r}.")
        if max_actions is not None and not positive_int(max_actions):
            raise ValueError(f"Expected `max_actions` an integer >= 1, got {max_actions!r}.")
        self.render_mode, self.method = render_mode, method
        self.shaping, self.penalty, self.lenient = float(shaping), float(penalty), bool(lenient)
        self.task = self.config.task_object
        simulation = self.config.simulation
        if demos is None:
            self.demo = _recorded(self.config)
        else:
            self.demo = load_or_record(Path(demos), self.task, self.config.demo_frames, simulation)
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
        self.scene = open_scene(simulation)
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
        from tsmrpm_bench.sim.camera import root_view_target

        if self._run is None:
            raise RuntimeError("Expected `reset` before `render`.")
        rope = self.trial.simulation.rope
        target = root_view_target(self.trial.state.root_pose, rope.length_m)
        return self.scene.snapshot(target, distance=2.25 * rope.length_m)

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
            reward += float(self.task.reward(self.outcome.row))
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
        encode = self.trial.observation.encode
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
        info = {name: plain(value) for name, value in self.recorder.base.items()}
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


def positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def plain(value: Any) -> Any:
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
