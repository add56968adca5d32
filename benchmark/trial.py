"""One trial: a test rope state, observed, planned by each method, executed and measured.

:func:`run_state` is the one trial path: the sweep and the replay both call it. It returns a
:class:`TrialOutcome` per method, whose `row` is a typed :class:`TrialRow` (the CSV columns
derive from its fields). Whatever goes wrong becomes the row's status and error message,
never an exception: `error` (planning, execution or metric), `unplannable` (a plan the robot
must not be sent: it grasps the root, which the other arm holds), or what the simulation
says (`unreachable`, `sim_error`).
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from contextlib import suppress
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import Demonstration
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.methods import Observation, Plan, make_plans, max_gripper_distance
from tsmrpm_bench.plugins import load_plugins
from tsmrpm_bench.sim.execute import Execution, execute
from tsmrpm_bench.sim.scene import Scene, root_frame
from tsmrpm_bench.tasks import TASKS, task_paper_distortion


@dataclass(frozen=True)
class TrialRow:
    """One row of trials.csv: a trial, i.e. a state (a grid point, `trial_id`) planned by one
    method; SI units; None is an empty cell.

    `distortion_m2` is the task's final-shape measure with the run's registration settings
    (a sweep's first values, so that it is one measure across the sweep; m^2);
    `paper_distortion_m2` is the paper's own measure, the objective of Eq. (1) with the plain
    algorithm (no affine regularisation, one start), on the same root-framed shapes.
    `overstretched` and `severed` are booleans; `severed_frame` is empty unless it severed.
    `noise_std_m` and `drop_fraction` are the observation's; `setting` lists the values of a
    config's swept settings for this trial ("noise_std_m=0.002; lam0=0.5"), empty without a
    sweep. `config_id` is the fingerprint of the config that ran it
    (:meth:`BenchConfig.fingerprint`).
    """

    trial_id: int
    task: str
    method: str
    p0_x_m: float
    p0_y_m: float
    theta0_deg: float
    l0_m: float
    theta_c_deg: float
    noise_std_m: float = 0.0
    drop_fraction: float = 0.0
    setting: str = ""
    registration_s: float | None = None
    distortion_m2: float | None = None
    paper_distortion_m2: float | None = None
    max_gripper_distance_m: float | None = None
    overstretched: bool | None = None
    max_executed_distance_m: float | None = None
    severed: bool | None = None
    severed_frame: int | None = None
    grasp_index: int | None = None
    ik_max_error_m: float | None = None
    sim_steps: int | None = None
    status: str = "ok"
    error: str = ""
    wall_s: float | None = None
    config_id: str = ""

    def as_dict(self) -> dict:
        """The row as the CSV writes it."""
        return {key: "" if value is None else value for key, value in asdict(self).items()}


COLUMNS = tuple(f.name for f in fields(TrialRow))
STATE_COLUMNS = ("p0_x_m", "p0_y_m", "theta0_deg", "l0_m", "theta_c_deg")
SETTING_COLUMNS = ("noise_std_m", "drop_fraction", "setting")
TIMING_COLUMNS = ("registration_s", "wall_s")
# Statuses of a state that did not finish: the worker running it died (killed from outside,
# or by the state itself); a resumed run tries it again.
RETRIED_STATUSES = ("worker_died",)


@dataclass(frozen=True)
class ObservedState:
    """A test rope and what the robot sees of it.

    Attributes
    ----------
    observation : Observation
        What the methods plan from.
    node_indices : (N',) array
        The rope node each observed point belongs to.
    nodes : (N + 1, 2) array
        Where the rope's nodes really are.
    """

    observation: Observation
    node_indices: np.ndarray
    nodes: np.ndarray


def observe(state: RopeState, grid_index: int, config: BenchConfig) -> ObservedState:
    """Observe the test rope of `state` with `config`'s noise and dropped points, seeded per
    state with ``np.random.default_rng([seed, grid_index])`` (so every swept setting of a state
    sees the same draws, scaled: paired comparisons); the root is always seen, exactly where
    the root gripper holds it."""
    rope = config.simulation.rope
    nodes = state.nodes(rope.length_m, rope.segments)
    rng = np.random.default_rng([config.seed, grid_index])
    noisy = nodes + rng.normal(0.0, config.noise_std_m, nodes.shape)
    kept = np.flatnonzero(
        (rng.random(len(nodes)) >= config.drop_fraction) | (np.arange(len(nodes)) == 0)
    )
    noisy[0] = nodes[0]  # where the root gripper holds the rope: known exactly
    observation = Observation(points=noisy[kept], rope_length_m=rope.length_m)
    return ObservedState(observation=observation, node_indices=kept, nodes=nodes)


@dataclass(frozen=True)
class TrialOutcome:
    """Everything one (state, method) trial produced: its row, and where they exist the plan
    and the execution (with the rope at every frame)."""

    row: TrialRow
    observed: ObservedState | None
    plan: Plan | None
    execution: Execution | None


def run_state(
    trial_id: int,
    config: BenchConfig,
    demo: Demonstration,
    scene: Scene,
    methods: tuple[str, ...] | None = None,
    on_tick: Callable[[], None] | None = None,
) -> list[TrialOutcome]:
    """Observe state `trial_id`, plan it with each of `methods` (default: the config's),
    execute and measure each plan. A row's `wall_s` is its own execution and metric plus an
    equal share of the state's observation and planning."""
    methods = config.methods if methods is None else methods
    setting, state, grid_index = config.trial(trial_id)
    base = state_columns(trial_id, config)
    _warm_up(methods, demo, state, grid_index, setting)
    started = time.perf_counter()
    try:
        observed = observe(state, grid_index, setting)
        plans = make_plans(methods, demo, observed.observation, setting.registration)
    except Exception as error:  # noqa: BLE001 - a failed trial is a row
        seconds = time.perf_counter() - started
        return [
            TrialOutcome(
                TrialRow(**base, method=m, status="error", error=_message(error), wall_s=seconds),
                None,
                None,
                None,
            )
            for m in methods
        ]
    shared_s = (time.perf_counter() - started) / len(methods)
    outcomes = []
    for method in methods:
        method_started = time.perf_counter()
        planned = plans[method]
        if planned.error is not None:
            row = TrialRow(**base, method=method, status="error", error=_message(planned.error))
            outcome = TrialOutcome(row, observed, None, None)
        else:
            try:
                outcome = _execute(
                    base, method, planned.plan, planned.registration_s, state, observed, demo,
                    config, scene, on_tick,
                )  # fmt: skip
            except Exception as error:  # noqa: BLE001 - a failed trial is a row
                row = TrialRow(**base, method=method, status="error", error=_message(error))
                outcome = TrialOutcome(row, observed, planned.plan, None)
        wall_s = time.perf_counter() - method_started + shared_s
        outcomes.append(replace(outcome, row=replace(outcome.row, wall_s=wall_s)))
    return outcomes


# (methods, registration settings) planned once in this process (and thread) by _warm_up.
_WARMED = threading.local()


def _warm_up(methods, demo, state, grid_index, setting) -> None:
    """Plan `state` once, untimed, the first time this process plans `methods` with these
    registration settings: the compiled registration's first call loads its kernels (on a
    new machine compiles them, tens of seconds), which is no part of a registration's time.
    Planning is deterministic, so the timed planning that follows is unchanged."""
    warmed = getattr(_WARMED, "keys", None)
    if warmed is None:
        warmed = _WARMED.keys = set()
    key = (methods, setting.registration)
    if key in warmed:
        return
    warmed.add(key)
    with suppress(Exception):  # the timed planning meets it again and records it
        observation = observe(state, grid_index, setting).observation
        make_plans(methods, demo, observation, setting.registration)


def _execute(
    base, method, plan: Plan, registration_s, state, observed, demo, config, scene, on_tick
) -> TrialOutcome:
    rope, task = config.simulation.rope, TASKS.get(config.task)
    nodes = observed.nodes
    on_rope = plan.grasp_on == "rope"
    grasp_index = int(plan.grasp_index if on_rope else observed.node_indices[plan.grasp_index])
    if not 0 <= grasp_index <= rope.segments:
        raise ValueError(f"Expected the plan's grasp on a rope node in [1, {rope.segments}], "
                         f"got node {grasp_index}.")  # fmt: skip
    planned_distance = max_gripper_distance(nodes[0], nodes[grasp_index], plan.waypoints)
    planned = dict(
        registration_s=registration_s,
        max_gripper_distance_m=planned_distance,
        overstretched=bool(rope.is_overstretched(planned_distance)),
        grasp_index=grasp_index,
    )
    if grasp_index == 0:
        message = "the plan grasps the root, which the other arm holds"
        row = TrialRow(**base, method=method, **planned, status="unplannable", error=message)
        return TrialOutcome(row, observed, plan, None)
    result = execute(
        scene,
        nodes,
        state.root_pose,
        grasp_index,
        plan.waypoints,
        plan.yaws,
        fixtures=task.fixtures(nodes, config.simulation),
        on_tick=on_tick,
    )
    status, error = result.status, result.error
    distortion = paper_distortion = float("nan")
    if status == "ok":
        try:
            final = _to_root_frame(result.final_nodes, state.root_pose)
            distortion = task.distortion(demo.final_nodes, final, config.registration)
            paper_distortion = task_paper_distortion(
                task, demo.final_nodes, final, config.registration
            )
        except Exception as failure:  # noqa: BLE001 - the measurements so far are kept
            status, error = "error", f"shape distortion: {_message(failure)}"
    row = TrialRow(
        **base,
        method=method,
        **planned,
        distortion_m2=distortion,
        paper_distortion_m2=paper_distortion,
        max_executed_distance_m=result.max_executed_distance_m,
        severed=bool(result.severed),
        severed_frame=result.severed_frame if result.severed else None,
        ik_max_error_m=result.ik_max_error_m,
        sim_steps=result.steps,
        status=status,
        error=error,
    )
    return TrialOutcome(row, observed, plan, result)


def state_columns(trial_id: int, config: BenchConfig) -> dict:
    """The columns that identify a row's trial: its id, task, the five state values, the
    observation's settings, the swept settings' values and the config's fingerprint."""
    setting, state, _ = config.trial(trial_id)
    swept = config.settings[trial_id // len(config.grid)]
    base = {"trial_id": trial_id, "task": config.task, "config_id": config.fingerprint()}
    base.update({column: getattr(state, column) for column in STATE_COLUMNS})
    base.update(
        noise_std_m=setting.noise_std_m,
        drop_fraction=setting.drop_fraction,
        setting="; ".join(f"{key.split('.', 1)[1]}={value}" for key, value in swept.items()),
    )
    return base


def _to_root_frame(points: np.ndarray, root_pose) -> np.ndarray:
    """Points (k, 3) with their planar part in the frame of the root pose (origin at P0, x
    along theta0); the training rope's root frame is the world frame, so final shapes compare
    directly."""
    origin, rotation = root_frame(root_pose)
    framed = np.array(points, dtype=float)
    framed[:, :2] = (framed[:, :2] - origin) @ rotation
    return framed


def _message(error: Exception) -> str:
    """One line: the exception and where it was raised."""
    frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({frame.filename.rsplit('/', 1)[-1]}:{frame.lineno})" if frame else ""
    return f"{type(error).__name__}: {error}{where}".replace("\n", " ")


def replay(
    trial_id: int,
    method: str,
    config: BenchConfig,
    demo: Demonstration,
    scene: Scene,
    on_tick: Callable[[], None] | None = None,
) -> TrialOutcome:
    """Run one (state, method) trial again, as the sweep does; its outcome."""
    return run_state(trial_id, config, demo, scene, methods=(method,), on_tick=on_tick)[0]


_PROCESS = threading.local()  # per process (and thread): the scenes a TrialRunner built


@dataclass(frozen=True)
class TrialRunner:
    """The sweep's picklable task: the rows of one state. Any `concurrent.futures.Executor`
    runs it; in each process (thread, for a thread pool) it loads the config's plug-ins, limits
    BLAS to one thread (threaded BLAS sums in a varying order, which would make rows differ in
    their last digits) and builds its scene once."""

    config: BenchConfig
    demonstration: Demonstration

    def __call__(self, trial_id: int) -> list[TrialRow]:
        scene = self._scene()
        outcomes = run_state(trial_id, self.config, self.demonstration, scene)
        return [outcome.row for outcome in outcomes]

    def _scene(self) -> Scene:
        scenes = getattr(_PROCESS, "scenes", None)
        if scenes is None:
            from threadpoolctl import threadpool_limits

            threadpool_limits(1)
            scenes = _PROCESS.scenes = {}
        if self.config.simulation not in scenes:
            load_plugins(self.config.plugins)
            scenes[self.config.simulation] = Scene(self.config.simulation)
        return scenes[self.config.simulation]
