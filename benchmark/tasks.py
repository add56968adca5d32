"""Manipulation tasks: each one object that owns its trial, registered by name as methods are
(see `plugins`).

A task owns
- its test states (`states`): the paper's L grid for `straighten` and `wind`, or states
  sampled from the run's seed (`SampledStates`), and the columns that name a state;
- its observation model (`observation_model`, set by the config's ``[observation]``): the
  rope's nodes with noise and drops (`records.NodeObservation`) by default;
- optionally its own rope and layout (`simulation`, a `sim.config.SimConfig`): the
  defaults of a config's ``[simulation]`` for it (the paper's otherwise);
- its demonstration, as the steps its scripted teacher makes on the training rope
  (`teacher`): grasps and releases by either arm, waypoints for one or both arms;
- what stands in the scene beside the rope (`fixtures`), as data;
- its scores (`scores`, typed columns of its own, and `score`), from which the report builds
  its tables.

The scene knows no task. A new task is one file that calls `register_task`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS, StateGrid
from tsmrpm_bench.plugins import Registry, hook
from tsmrpm_bench.records import (
    Column,
    NodeObservation,
    ObservationModel,
    Scores,
    Trial,
    TrialResult,
    expected_type,
    row_columns,
)
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import Cylinder, Step, root_frame


@runtime_checkable
class Task(Protocol):
    """The protocol of a task (`RopeTask` gives the defaults)."""

    @property
    def name(self) -> str: ...

    @property
    def training_state(self) -> Any:
        """The rope the teacher demonstrates on (a state as `states` gives them)."""

    @property
    def observation_model(self) -> type[ObservationModel]:
        """The observation model, whose settings are the config's ``[observation]``."""

    @property
    def state_columns(self) -> tuple[Column, ...]:
        """The columns that name a test state."""

    @property
    def scores(self) -> tuple[Column, ...]:
        """Its typed score columns, summarised by the report."""

    def states(self, grid: StateGrid, seed: int) -> Sequence[Any]:
        """The test states (each with `nodes(length_m, segments)` and `root_pose`), in
        trial-id order; `grid` is the config's ``[grid]``."""

    def fixtures(self, nodes: np.ndarray, config: SimConfig) -> tuple[Cylinder, ...]:
        """What stands beside a rope lying at `nodes` (N + 1, 2), in training and at test."""

    def teacher(self, frames: int, config: SimConfig) -> tuple[Step, ...]:
        """The demonstration's steps on the training rope, `frames` waypoints a motion."""

    def score(self, result: TrialResult) -> Scores:
        """The values of the task's `scores` columns for one trial; `result.execution` is
        None where the first step could not be executed."""

    @property
    def simulation(self) -> SimConfig:
        """Its rope and layout: the defaults of a config's ``[simulation]``."""

    def reward(self, values: Mapping[str, Any]) -> float:
        """The Gymnasium environments' reward at a trial's end, from its row's `values`."""

    def settings_of(self, table: dict[str, Any]) -> dict[str, Any]:
        """The config's ``[task]`` table as the task's fields, checked; ValueError naming a
        key it does not know or a value of the wrong type."""

    def configured(self, settings: dict[str, Any]) -> Task:
        """The task with `settings` (from `settings_of`)."""

    @property
    def reference(self) -> Any:
        """What the report sets a run beside (the paper's Table I, `paper.table.PAPER`), or
        None."""

    def report_figures(self, trials: Any, config: Any, demo: Any, folder: Any, conditions: Any):
        """The report's figures of a run of the task, as `report.figures.Figures`."""


# What a task must have; the other hooks of `Task` have `RopeTask`'s defaults.
REQUIRED_HOOKS = ("name", "training_state", "observation_model", "state_columns", "scores",
                  "states", "fixtures", "teacher", "score", "simulation", "reward")  # fmt: skip
# Declared in version 0.7: a task without them runs on `RopeTask`'s with a warning.
DECLARED_HOOKS = ("simulation", "reward", "settings_of", "configured", "reference",
                  "report_figures")  # fmt: skip

TASKS: Registry[Task] = Registry("task")


def columns_of(task: Task, model: type[ObservationModel] | None = None) -> tuple[Column, ...]:
    """The columns of `task`'s rows, observed by `model` (default the task's own): what the
    observation measures of itself goes before the task's scores."""
    model = model or task.observation_model
    scores = (*model.measured, *task.scores)
    return row_columns(task.state_columns, model.columns, scores)


def trial_columns(task: Task, model: type[ObservationModel] | None = None) -> list[str]:
    """The columns that say which trial a row is of, beside its id: the state's, the
    observation's settings and the swept settings."""
    named = (*task.state_columns, *(model or task.observation_model).columns)
    return [*(column.name for column in named), "setting"]


def identity(trial: Trial) -> dict:
    """The cells that identify a trial's rows: its id, task, state, observation settings,
    swept settings, the engine and the config's fingerprint."""
    cells = {"trial_id": trial.trial_id, "task": trial.task, "config_id": trial.config_id}
    cells["engine"] = trial.simulation.engine
    for column in task_of(trial).state_columns:
        cells[column.name] = getattr(trial.state, column.name)
    for column in trial.observation.columns:
        cells[column.name] = getattr(trial.observation, column.name)
    cells["setting"] = trial.setting
    return cells


def task_of(trial: Trial) -> Task:
    """The trial's task, with the config's ``[task]`` settings."""
    return configured_task(trial.task, trial.task_settings)


@functools.lru_cache(maxsize=64)
def configured_task(name: str, settings: tuple[tuple[str, Any], ...]) -> Task:
    task = TASKS.get(name)
    return hook(task, "configured", RopeTask)(dict(settings)) if settings else task


def register_task(task: Task) -> Task:
    """Make `task` available by its name (to configs and the CLI). A task without the hooks
    version 0.7 declares (`DECLARED_HOOKS`) is registered with a DeprecationWarning, and gets
    `RopeTask`'s defaults until version 0.8."""
    missing = [name for name in REQUIRED_HOOKS if not hasattr(task, name)]
    if missing:
        raise TypeError(
            f"Expected a task with {', '.join(f'`{name}`' for name in REQUIRED_HOOKS)} (subclass "
            "tsmrpm_bench.tasks.RopeTask for the defaults of `simulation`, `reward` and more), "
            f"got {type(task)!r}, which lacks {', '.join(f'`{name}`' for name in missing)}."
        )
    for name in DECLARED_HOOKS:
        hook(task, name, RopeTask)  # says which it lacks, once
    return TASKS.register(task)


@dataclass(frozen=True)
class SampledStates(Sequence):
    """`size` test states drawn from a seed: state i is ``sample(default_rng([seed, i]))``,
    the same whatever else the run holds."""

    size: int
    seed: int
    sample: Callable[[np.random.Generator], Any]

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, index):
        if not 0 <= index < self.size:
            raise IndexError(f"Expected a state index in [0, {self.size}), got {index}.")
        return self.sample(np.random.default_rng([self.seed, index]))


class RopeTask:
    """Defaults of a task on the paper's rope: the L grid's states, the node observation, no
    fixtures. A task subclasses it (as a frozen dataclass with `name` and `training_state`)
    and gives its `teacher`, `scores` and `score`."""

    observation_model: ClassVar[type[ObservationModel]] = NodeObservation
    simulation: ClassVar[SimConfig] = SimConfig()  # the paper's rope and layout
    state_columns: ClassVar[tuple[Column, ...]] = ROPE_STATE_COLUMNS
    scores: ClassVar[tuple[Column, ...]] = ()

    def states(self, grid: StateGrid, seed: int) -> Sequence[Any]:
        return grid

    def fixtures(self, nodes, config) -> tuple[Cylinder, ...]:
        return ()

    reference: ClassVar[Any] = None  # the paper's tasks set theirs beside its Table I

    def reward(self, values: Mapping[str, Any]) -> float:
        """No reward: a task gives its own (`PaperScores.reward`, the loop's)."""
        return 0.0

    def settings_of(self, table: dict[str, Any]) -> dict[str, Any]:
        """Its dataclass fields of a number, a flag or a name (all but `name`)."""
        fields: dict[str, Any] = {}
        if dataclasses.is_dataclass(self):
            fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
            fields.pop("name", None)
        settable = sorted(k for k, v in fields.items() if isinstance(v, bool | int | float | str))
        settings = {}
        for key, value in table.items():
            if key not in fields:
                raise ValueError(
                    f"unknown key '{key}' in [task]; the {self.name} task's settings are "  # type: ignore[attr-defined]
                    f"{', '.join(settable) or 'none'}"
                )
            default = fields[key]
            if not isinstance(default, bool | int | float | str):
                raise ValueError(
                    f"task.{key} is a {type(default).__name__}, which a config does not set"
                )
            if (expected := expected_type(default, value)) is not None:
                raise ValueError(f"task.{key} must be {expected}, got {value!r}")
            settings[key] = float(value) if isinstance(default, float) else value
        return settings

    def configured(self, settings: dict[str, Any]) -> Any:
        """The task with its fields set (its own checks run)."""
        return dataclasses.replace(self, **settings) if settings else self  # type: ignore[type-var]

    def report_figures(self, trials, config, demo, folder, conditions):
        """The trial in which the methods first differ in the task's first rate score, step
        by step (`report.replays.steps_figure`)."""
        from tsmrpm_bench.report.figures import Figures, replayable, replays
        from tsmrpm_bench.report.plots import task_trial

        rates = [column.name for column in self.scores if column.summary == "rate"]
        if not rates:
            return Figures(notes=(f"The task {self.name} has no rate to show a trial by.",))
        shown = task_trial(trials, rates[0])
        if blocked := replayable(config, demo, trials, ("steps.png",), shown):
            return Figures(notes=(blocked,))
        methods = list(dict.fromkeys(trials["method"]))
        assert shown is not None  # else `replayable` says why
        drawn = replays().steps_figure(
            shown.trial_id, methods, config, demo, folder / "steps.png", shown.why
        )
        return Figures(drawn=(drawn,))


# -- what several tasks score and measure -----------------------------------------------

SHAPE_UNIT = "1e-5 m²"
# What the simulation did, for any task that executes grasps and motions.
EXECUTION_SCORES = (
    Column(
        "max_executed_distance_m", "float", "largest gripper distance the simulation reached (m)"
    ),
    Column("severed", "bool", "True when the simulated rope severed", summary="rate"),
)


def to_root_frame(points: np.ndarray, root_pose) -> np.ndarray:
    """Points (k, 3) with their planar part in the frame of the root pose (origin at P0, x
    along theta0); the training rope's root frame is the world frame, so final shapes compare
    directly."""
    origin, rotation = root_frame(root_pose)
    framed = np.array(points, dtype=float)
    framed[:, :2] = (framed[:, :2] - origin) @ rotation
    return framed


def crossings_from_above(nodes: np.ndarray) -> list[tuple[float, float, bool]]:
    """A rope's crossings seen from above: (s_near, s_far, far_over) for every pair of
    segments that are not neighbours and cross in the table's plane, s the crossing's
    position in segments from the root (s_near < s_far), far_over whether the part nearer
    the free end lies on top there; in the order of the near segment, then the far one."""
    planar, heights = nodes[:, :2], nodes[:, 2]
    found = []
    for near_segment in range(len(nodes) - 1):
        start, along = planar[near_segment], planar[near_segment + 1] - planar[near_segment]
        for far_segment in range(near_segment + 2, len(nodes) - 1):
            other, across = planar[far_segment], planar[far_segment + 1] - planar[far_segment]
            denominator = along[0] * across[1] - along[1] * across[0]
            if abs(denominator) < 1e-15:
                continue  # parallel
            gap = other - start
            t = (gap[0] * across[1] - gap[1] * across[0]) / denominator  # along the near one
            u = (gap[0] * along[1] - gap[1] * along[0]) / denominator  # along the far one
            if 0.0 <= t < 1.0 and 0.0 <= u < 1.0:
                low, rise = heights[near_segment], heights[near_segment + 1]
                high, climb = heights[far_segment], heights[far_segment + 1]
                near = low + t * (rise - low)
                far = high + u * (climb - high)
                found.append((near_segment + t, far_segment + u, bool(far > near)))
    return found


def gripper_distance_3d(root: np.ndarray, grasp: np.ndarray, waypoints: np.ndarray) -> float:
    """The largest straight-line distance between the root gripper at `root` (3,) and the free
    gripper along a plan that starts at `grasp` (3,) and goes through `waypoints` (T, 3) in
    straight lines (convex along each, so the largest is at a waypoint or the grasp)."""
    path = np.vstack([grasp, waypoints])
    return float(np.linalg.norm(path - root, axis=1).max())


# The terminal reward's penalties (PaperScores.reward), in the distortion's unit (1e-5 m^2): an
# overstretching plan or a severed rope costs as much as Table I's mean TPS-RPM distortion,
# a failed trial more than either.
REWARD_PENALTY = 10.0
FAILED_PENALTY = 50.0


# What moved to `tsmrpm_bench.paper` in version 0.7: importable from here until version 0.8.
_MOVED_TO_PAPER = ("PAPER_SCORES", "PaperScores", "Straighten", "Wind", "STRAIGHTEN_REACH",
                   "planar_distortion", "max_gripper_distance", "one_grasp_step")  # fmt: skip


def __getattr__(name: str):
    if name not in _MOVED_TO_PAPER:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import warnings

    from tsmrpm_bench.paper import tasks

    warnings.warn(
        f"tsmrpm_bench.tasks.{name} moved to tsmrpm_bench.paper.tasks in version 0.7: import it "
        "from there; this name goes in version 0.8.",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(tasks, name)
