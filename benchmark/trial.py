"""One trial: a test rope state, observed before each step, planned by each method, executed
and scored by its task.

`run_trial` is the one trial path: the sweep and the replay both call it. It returns a
`TrialOutcome` per method, whose `row` is a typed `records.Row` (the task's
columns, `columns_of`). The first step is planned by every method from one observation
(methods with equal requests share its registration); each method's trial then runs its steps
in one scene, observing the rope again before every later step. Whatever goes wrong becomes
the row's status and error message, never an exception (`records.Status`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from contextlib import suppress
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from tsmrpm_bench.camera import Unobserved
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.engines import Scene, open_scene
from tsmrpm_bench.methods import Method, PlannedMethod, make_plans
from tsmrpm_bench.plugins import load_plugins
from tsmrpm_bench.records import (
    Demonstration,
    Observed,
    Plan,
    Row,
    Status,
    Trial,
    TrialResult,
    error_message,
)
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.sim.records import Execution, Grasp, Step
from tsmrpm_bench.tasks import columns_of, identity, task_of


def observe(
    trial: Trial, nodes: np.ndarray, step: int, frame: int = 0, scene: Scene | None = None
) -> Observed:
    """Observe the rope lying at `nodes` before `step` with the trial's observation model,
    seeded with ``default_rng([seed, state_index])`` for the first step (so every swept
    setting of a state sees the same draws, scaled: paired comparisons) and
    ``[seed, state_index, step]`` for a later one; after `frame` > 0 waypoints of the step
    (the Gymnasium environments observe after every one) ``[seed, state_index, step, frame]``.
    A model that sees the scene (a camera, `needs_scene`) renders `scene`."""
    key = [trial.seed, trial.state_index] + ([step] if step or frame else [])
    rng = np.random.default_rng(key + ([frame] if frame else []))
    rope = trial.simulation.rope
    model = trial.observation
    if model.needs_scene:
        return model.observe(nodes, rng, rope.length_m, trial.state.root_pose, scene=scene)
    return model.observe(nodes, rng, rope.length_m, trial.state.root_pose)


def first_observation(trial: Trial, nodes: np.ndarray, scene: Scene) -> Observed:
    """The observation every method plans the first step from: of the scene as a trial
    starts (the rope on `nodes`, the arms at home) for a model that sees the scene."""
    if trial.observation.needs_scene:
        task = task_of(trial)
        scene.build(nodes, trial.state.root_pose, task.fixtures(nodes, trial.simulation))
    return observe(trial, nodes, 0, scene=scene)


@dataclass(frozen=True)
class TrialOutcome:
    """Everything one (trial, method) produced: its row, and where they exist the
    observations and plans of its steps and the execution (with the rope at every frame)."""

    row: Row
    observed: tuple[Observed, ...]
    plans: tuple[Step, ...]
    execution: Execution | None

    @property
    def plan(self) -> Step | None:
        """The first step's plan."""
        return self.plans[0] if self.plans else None


def run_trial(
    trial: Trial,
    demo: Demonstration,
    scene: Scene,
    methods: tuple[str, ...] | None = None,
    on_tick: Callable[[], None] | None = None,
) -> list[TrialOutcome]:
    """Run `trial` with each of `methods` (default: all of the trial's). A row's `wall_s` is
    its own execution and scores plus an equal share of the first observation and planning."""
    chosen = trial.methods if methods is None else tuple(trial.method(m) for m in methods)
    task = task_of(trial)
    columns = columns_of(task, type(trial.observation))
    base = identity(trial)
    nodes = trial.state.nodes(trial.simulation.rope.length_m, trial.simulation.rope.segments)
    _warm_up(chosen, demo, trial, nodes, scene)
    started = time.perf_counter()
    try:
        observed = first_observation(trial, nodes, scene)
        plans = make_plans(chosen, demo, 0, observed.observation)
    except Exception as error:  # noqa: BLE001 - a failed trial is a row
        seconds = time.perf_counter() - started
        status = Status.UNOBSERVED if isinstance(error, Unobserved) else Status.ERROR
        return [
            TrialOutcome(
                Row(
                    columns,
                    **base,
                    method=m.name,
                    status=status,
                    error=error_message(error),
                    wall_s=seconds,
                ),
                (),
                (),
                None,
            )  # fmt: skip
            for m in chosen
        ]
    shared_s = (time.perf_counter() - started) / len(chosen)
    outcomes = []
    for method in chosen:
        method_started = time.perf_counter()
        try:
            outcome = _MethodTrial(trial, method, demo, scene, nodes, on_tick).run(
                observed, plans[method.name]
            )
        except Exception as error:  # noqa: BLE001 - a failed trial is a row
            row = Row(columns, **base, method=method.name, status=Status.ERROR,
                      error=error_message(error))  # fmt: skip
            outcome = TrialOutcome(row, (observed,), (), None)
        wall_s = time.perf_counter() - method_started + shared_s
        outcomes.append(replace(outcome, row=outcome.row.replace(wall_s=wall_s)))
    return outcomes


class TrialRecorder:
    """What one (trial, method) did: the observation before each step, each step as sent to
    the robot and the planning time; it scores them into the row. The sweep's trial and the
    Gymnasium environments record through it."""

    def __init__(
        self,
        trial: Trial,
        demo: Demonstration,
        method: str,
        registration_s: float | None = 0.0,
    ):
        self.trial, self.demo, self.method = trial, demo, method
        self.task = task_of(trial)
        self.columns = columns_of(self.task, type(trial.observation))
        self.base = identity(trial)
        self.observed: list[Observed] = []
        self.plans: list[Step] = []
        self.registration_s = registration_s

    def row(self, **cells) -> Row:
        measured = self.observed[0].measured if self.observed else {}
        return Row(self.columns, **self.base, method=self.method, **measured, **cells)

    def result(self, execution: Execution | None) -> TrialResult:
        return TrialResult(
            self.trial, self.demo, tuple(self.observed), tuple(self.plans), execution
        )

    def failed(self, status: Status, message: str, run: Run | None) -> TrialOutcome:
        """A trial whose step could not be planned or sent: the scores of what was planned
        and, after a first step, executed."""
        if not self.plans:
            row = self.row(status=status, error=message)
            return TrialOutcome(row, tuple(self.observed), (), None)
        execution = run.result() if run is not None else None
        scores = self.task.score(self.result(execution))
        cells = dict(scores.values)
        if execution is not None:
            cells.update(ik_max_error_m=execution.ik_max_error_m, sim_steps=execution.steps)
        row = self.row(registration_s=self.registration_s, **cells, status=status, error=message)
        return TrialOutcome(row, tuple(self.observed), tuple(self.plans), execution)

    def finish(self, execution: Execution) -> TrialOutcome:
        scores = self.task.score(self.result(execution))
        status, error = Status(execution.status), execution.error
        if scores.error and status == Status.OK:
            status, error = Status.ERROR, scores.error
        row = self.row(
            registration_s=self.registration_s,
            **scores.values,
            ik_max_error_m=execution.ik_max_error_m,
            sim_steps=execution.steps,
            status=status,
            error=error,
        )
        return TrialOutcome(row, tuple(self.observed), tuple(self.plans), execution)


def resolve(plan: Plan, observed: Observed, segments: int, settle_s: float | None = None) -> Step:
    """A method's plan as sent to the robot: its grasps on rope nodes (of a rope of
    `segments` segments), settling `settle_s` after its motions (the demonstration step's own;
    None: the scene's)."""
    grasps = []
    for grasp in plan.grasps:
        on_rope = grasp.on == "rope"
        node = int(grasp.index if on_rope else observed.node_indices[grasp.index])
        if not 0 <= node <= segments:
            raise ValueError(f"Expected the plan's grasp on a rope node in [0, {segments}], "
                             f"got node {node}.")  # fmt: skip
        grasps.append(Grasp(grasp.arm, node, grasp.yaw, grasp.rigid))
    return Step(plan.releases, tuple(grasps), plan.motions, settle_s)


class _MethodTrial(TrialRecorder):
    """One method's trial of several steps in one scene."""

    def __init__(
        self,
        trial: Trial,
        method: Method[Any],
        demo: Demonstration,
        scene: Scene,
        nodes: np.ndarray,
        on_tick: Callable[[], None] | None,
    ):
        super().__init__(trial, demo, method.name)
        self.method_object, self.scene, self.nodes = method, scene, nodes
        self.on_tick = on_tick

    def run(self, first: Observed, planned: PlannedMethod) -> TrialOutcome:
        run: Run | None = None
        ended: Execution | None = None
        method = self.method_object
        for index in range(len(self.demo.steps)):
            if index == 0 or method.observes_once:
                observed = first
            else:
                assert run is not None  # the first step started it
                nodes_now = run.nodes()[:, : first.nodes.shape[1]]
                try:
                    observed = observe(self.trial, nodes_now, index, scene=self.scene)
                except Unobserved as error:
                    return self.failed(Status.UNOBSERVED, str(error), run)
            if index > 0:
                planned = make_plans((method,), self.demo, index, observed.observation)[method.name]
            self.observed.append(observed)
            if planned.error is not None:
                return self.failed(Status.ERROR, error_message(planned.error), run)
            assert planned.plan is not None  # a method that did not fail planned
            self.registration_s = (self.registration_s or 0.0) + planned.registration_s
            segments = self.trial.simulation.rope.segments
            settle_s = self.demo.steps[index].step.settle_s
            step = resolve(planned.plan, observed, segments, settle_s)
            self.plans.append(step)
            if problem := held_twice(step, run):
                return self.failed(Status.UNPLANNABLE, problem, run)
            if run is None:
                fixtures = self.task.fixtures(self.nodes, self.trial.simulation)
                run = Run.start(
                    self.scene, self.nodes, self.trial.state.root_pose, fixtures, self.on_tick
                )
            ended = run.perform(step)
            if ended is not None:
                break
        assert run is not None  # a demonstration has a step
        return self.finish(ended or run.result())


def held_twice(step: Step, run: Run | None) -> str:
    """Why `step` must not be sent: it grasps a node another arm holds (after the step's
    releases), or two arms grasp one node; empty when it may be."""
    holding = {} if run is None else dict(run.held_nodes())
    for arm in step.releases:
        holding.pop(arm, None)
    for grasp in step.grasps:
        holding.pop(grasp.arm, None)
    for grasp in step.grasps:
        other = next((arm for arm, node in holding.items() if node == grasp.node), None)
        if other is not None:
            where = "the root" if grasp.node == 0 else f"node {grasp.node}"
            return f"the plan grasps {where}, which the other arm holds"
        holding[grasp.arm] = grasp.node
    return ""


# (methods, their settings) planned once in this process (and thread) by _warm_up.
_WARMED = threading.local()


def _warm_up(methods, demo, trial, nodes, scene) -> None:
    """Plan the trial's first step once, untimed, the first time this process plans these
    methods: the compiled registration's first call loads its kernels (on a new machine
    compiles them, tens of seconds), which is no part of a registration's time. Planning is
    deterministic, so the timed planning that follows is unchanged."""
    warmed = getattr(_WARMED, "keys", None)
    if warmed is None:
        warmed = _WARMED.keys = set()
    if methods in warmed:
        return
    warmed.add(methods)
    with suppress(Exception):  # the timed planning meets it again and records it
        make_plans(methods, demo, 0, first_observation(trial, nodes, scene).observation)


def replay(
    trial: Trial,
    method: str,
    demo: Demonstration,
    scene: Scene,
    on_tick: Callable[[], None] | None = None,
) -> TrialOutcome:
    """Run one (trial, method) again, as the sweep does; its outcome."""
    return run_trial(trial, demo, scene, methods=(method,), on_tick=on_tick)[0]


_PROCESS = threading.local()  # per process (and thread): the scenes a TrialRunner built


@dataclass(frozen=True)
class TrialRunner:
    """The sweep's picklable task: the rows of one trial. Any `concurrent.futures.Executor`
    runs it; in each process (thread, for a thread pool) it loads the config's plug-ins, limits
    BLAS to one thread (threaded BLAS sums in a varying order, which would make rows differ in
    their last digits) and builds its scene once."""

    config: BenchConfig
    demonstration: Demonstration

    def __call__(self, trial_id: int) -> list[Row]:
        load_plugins(self.config.plugins)  # before the trial's methods are looked up
        trial = self.config.trial(trial_id)
        outcomes = run_trial(trial, self.demonstration, self._scene(trial))
        return [outcome.row for outcome in outcomes]

    def _scene(self, trial: Trial) -> Scene:
        scenes = getattr(_PROCESS, "scenes", None)
        if scenes is None:
            from threadpoolctl import threadpool_limits

            threadpool_limits(1)
            scenes = _PROCESS.scenes = {}
        if trial.simulation not in scenes:
            scenes[trial.simulation] = open_scene(trial.simulation)
        return scenes[trial.simulation]
