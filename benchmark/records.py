"""The records that cross the harness's parts: plain data, NumPy only.

A config yields frozen `Trial` records, each holding exactly the settings it uses; a
trial observes the rope before each step (`Observation`), asks each method for that
step's `Plan`, executes it and ends in one typed `Row` per method, whose columns
are the harness's own and the task's scores (`Column`). `Demonstration` is the
task's recorded demonstration, step by step; `Status` says how a trial ended.

Nothing here imports PyBullet: the config, the methods, the tasks, the report and `compare`
read and write these records without the simulator.
"""

from __future__ import annotations

import json
import traceback
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from dataclasses import fields as dataclass_fields
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np
from tsmrpm_bench.errors import UserError
from tsmrpm_bench.plugins import Registry
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import Execution, Grasp, Motion, Step

from tsmrpm import RPMConfig

if TYPE_CHECKING:  # the environments' extra: imported where a space is made
    import gymnasium


class Status(StrEnum):
    """How a trial ended; the row's `status`. A severed rope is an outcome: `ok`."""

    OK = "ok"
    UNREACHABLE = "unreachable"  # a grasp or waypoint the arm cannot reach
    UNPLANNABLE = "unplannable"  # a plan the robot must not be sent (it grasps a held node)
    SIM_ERROR = "sim_error"  # the physics went wrong (non-finite, too fast, torn segments)
    ERROR = "error"  # planning, execution or a score raised
    UNOBSERVED = "unobserved"  # the observation saw none of the rope (a camera)
    WORKER_DIED = "worker_died"  # the worker process died running it; a resumed run retries

    @property
    def retried(self) -> bool:
        """Whether a resumed run runs a trial of this status again."""
        return self is Status.WORKER_DIED


def error_message(error: BaseException) -> str:
    """One line: the exception and where it was raised."""
    frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({frame.filename.rsplit('/', 1)[-1]}:{frame.lineno})" if frame else ""
    return f"{type(error).__name__}: {error}{where}".replace("\n", " ")


@dataclass(frozen=True)
class Column:
    """A column of trials.csv: its name (SI units in it), type and meaning, and how the report
    summarises it.

    Attributes
    ----------
    name : str
    kind : {"float", "int", "bool", "str"}
    doc : str
        What it holds (the run folder's README lists it).
    summary : {"", "rate", "spread"}
        "rate": a boolean counted over all of a method's trials, with its 95% interval;
        "spread": a number's mean, sd, median and quartiles over the trials that ran ok;
        "": not in the report's table.
    label : str
        The table's header for it (default: the name).
    scale : float
        The table shows value * scale ...
    unit : str
        ... in this unit.
    digits : int
        Decimals shown.
    optional : bool
        Whether rows of an older format may lack it (the report then leaves it out).
    """

    name: str
    kind: str
    doc: str
    summary: str = ""
    label: str = ""
    scale: float = 1.0
    unit: str = ""
    digits: int = 3
    optional: bool = False

    def __post_init__(self):
        if self.kind not in ("float", "int", "bool", "str"):
            raise ValueError(
                f"Expected a column's `kind` float, int, bool or str, got {self.kind!r}."
            )
        if self.summary not in ("", "rate", "spread"):
            raise ValueError(f"Expected `summary` '', 'rate' or 'spread', got {self.summary!r}.")

    @property
    def heading(self) -> str:
        return self.label or self.name


# -- observing and planning ------------------------------------------------------------------


@dataclass(frozen=True)
class Observation:
    """What the robot knows of the rope when it plans a step.

    Attributes
    ----------
    points : (N', D) array
        The observed point cloud, root first. The root is always seen, where the root gripper
        holds it (the robot knows its own gripper's position exactly).
    rope_length_m : float
        The physical rope's length, which a robot knows without seeing it.
    root_pose : (x, y, yaw)
        Where the root gripper holds the root, and its heading.
    rope : (N + 1, D) array or None
        The rope's nodes in order from the root, where the points are an unordered cloud
        that perception traced them in (the camera); None where the points are the rope's
        nodes themselves, or where tracing failed.
    ordered : bool
        Whether `points` are the rope's nodes in order from the root (False for a cloud).
    """

    points: np.ndarray
    rope_length_m: float
    root_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rope: np.ndarray | None = None
    ordered: bool = True

    @property
    def dim(self) -> int:
        """D: 2 for a rope seen on the table's plane, 3 for one seen in space. Methods
        register and plan in these dimensions."""
        return int(self.points.shape[1])


@dataclass(frozen=True)
class Observed:
    """An observation and what it hides: the truth the scores compare with.

    Attributes
    ----------
    observation : Observation
        What the methods plan from.
    node_indices : (N',) array
        The rope node each observed point belongs to.
    nodes : (N + 1, D) array
        Where the rope's nodes really are.
    measured : dict
        What the observation measured of itself, by column (the model's `measured` columns).
    """

    observation: Observation
    node_indices: np.ndarray
    nodes: np.ndarray
    measured: dict[str, Any] = field(default_factory=dict)


class ObservationModel(Protocol):
    """The protocol of an observation model (`ObservationDefaults` gives the defaults): a
    frozen dataclass whose fields are its settings (the config's ``[observation]``, with
    ``model = NAME``), registered by `register_observation`. A model that sees the scene (the
    camera) declares ``needs_scene = True`` and takes ``scene=`` in `observe`
    (`trial.observe` passes it); `measured` are the columns of what it measures of itself."""

    __dataclass_fields__: ClassVar[dict[str, Any]]
    name: ClassVar[str]  # the config's `model`
    columns: ClassVar[tuple[Column, ...]]  # its settings' columns, in every row
    needs_scene: ClassVar[bool]
    measured: ClassVar[tuple[Column, ...]]

    def observe(
        self,
        nodes: np.ndarray,
        rng: np.random.Generator,
        rope_length_m: float,
        root_pose: tuple[float, float, float],
    ) -> Observed:
        """Observe the rope lying at `nodes` (N + 1, D); the root is seen exactly."""

    @classmethod
    def settings_of(cls, table: dict[str, Any]) -> dict[str, Any]:
        """The config's ``[observation]`` table (less `model`) as the model's fields, each
        value as written (a swept one too); ValueError naming a key it does not know."""

    @classmethod
    def configured(cls, settings: dict[str, Any]) -> Any:
        """The model with `settings` (one value each); ValueError naming the setting that is
        of the wrong type or out of range."""

    def registration_note(self, methods: Sequence[Any]) -> str:
        """What the report says of the methods' registrations under this model ("" for the
        general note, from the methods' requests)."""

    def report_figures(self, trials: Any, config: Any, demo: Any, folder: Path) -> Any:
        """The report's figures of this observation, as `report.Figures`."""

    def space(self, nodes: int, dim: int) -> gymnasium.spaces.Space:
        """The Gymnasium space of what it observes of a rope of `nodes` nodes in `dim`
        dimensions."""

    def encode(self, observed: Observed, nodes: int) -> Any:
        """`observed` as `space` holds it."""


class ObservationDefaults:
    """The defaults of an observation model's hooks: it does not see the scene, measures
    nothing of itself, its config table is its fields, the report says nothing of it, and it
    has no Gymnasium space until it declares one (`space` and `encode` raise
    NotImplementedError)."""

    needs_scene: ClassVar[bool] = False
    measured: ClassVar[tuple[Column, ...]] = ()

    @classmethod
    def settings_of(cls, table: dict[str, Any]) -> dict[str, Any]:
        fields = {f.name for f in dataclass_fields(cls)}  # type: ignore[arg-type]
        for key in table:
            if key not in fields:
                raise ValueError(
                    f"observation.{key} is not a setting of the {cls.name} observation (its "  # type: ignore[attr-defined]
                    f"settings: {', '.join(sorted(fields))})"
                )
        return dict(table)

    @classmethod
    def configured(cls, settings: dict[str, Any]) -> Any:
        defaults = cls()
        for key, value in settings.items():
            if (expected := expected_type(getattr(defaults, key), value)) is not None:
                raise ValueError(f"observation.{key} must be {expected}, got {value!r}")
        try:
            return cls(**settings)
        except (TypeError, ValueError) as error:
            raise ValueError(f"[observation]: {error}") from None

    def registration_note(self, methods: Sequence[Any]) -> str:
        return ""

    def report_figures(self, trials: Any, config: Any, demo: Any, folder: Path) -> Any:
        return None

    def space(self, nodes: int, dim: int) -> gymnasium.spaces.Space:
        """The Gymnasium space of what this model observes of a rope of `nodes` nodes in
        `dim` dimensions (the environments' observation of the rope)."""
        raise NotImplementedError(
            f"{type(self).__qualname__} declares no Gymnasium space: declare its `space` and "
            "`encode` hooks to run it in the Gymnasium environments."
        )

    def encode(self, observed: Observed, nodes: int) -> Any:
        """`observed` (of a rope of `nodes` nodes) as `space` holds it."""
        raise NotImplementedError(
            f"{type(self).__qualname__} declares no Gymnasium encoding: declare its `space` and "
            "`encode` hooks to run it in the Gymnasium environments."
        )


def expected_type(default: Any, value: Any) -> str | None:
    """What a setting whose default is `default` must be, where `value` is not that; None
    where it is (a default of None takes anything: the model checks it)."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if isinstance(default, bool):
        return None if isinstance(value, bool) else "true or false"
    if isinstance(default, int):
        return None if number and isinstance(value, int) else "an integer"
    if isinstance(default, float):
        return None if number else "a number"
    if isinstance(default, str):
        return None if isinstance(value, str) else "a name"
    return None


# A quarter of the paper's rope: beyond it nothing of the rope is seen.
MAX_NOISE_STD_M = 0.1

OBSERVATIONS: Registry[type[ObservationModel]] = Registry("observation")


# An observation model's hooks (the kind is new in version 0.7: all are required, and
# `ObservationDefaults` gives all but these three).
OBSERVATION_HOOKS = ("name", "columns", "observe", "needs_scene", "measured", "settings_of",
                     "configured", "registration_note", "report_figures", "space",
                     "encode")  # fmt: skip


def register_observation(model: type[ObservationModel]) -> type[ObservationModel]:
    """Make the observation model `model` (a class) available to configs by its `name`."""
    missing = [name for name in OBSERVATION_HOOKS if not hasattr(model, name)]
    if missing or not isinstance(model, type):
        raise TypeError(
            "Expected an observation model class with `name`, `columns` and `observe`, "
            "subclassing tsmrpm_bench.records.ObservationDefaults for the other hooks, got "
            f"{model!r}" + (f", which lacks {', '.join(missing)}." if missing else ".")
        )
    return OBSERVATIONS.register(model)


@dataclass(frozen=True)
class NodeObservation(ObservationDefaults):
    """The default observation model: the rope's nodes, each with Gaussian noise, some dropped.

    Attributes
    ----------
    noise_std_m : float
        Standard deviation of the noise on every observed node but the root.
    drop_fraction : float
        Chance of each node but the root to be missing.
    """

    noise_std_m: float = 0.0
    drop_fraction: float = 0.0
    name: ClassVar[str] = "nodes"
    # Its settings are columns of every row (a study compares them).
    columns: ClassVar[tuple[Column, ...]] = (
        Column(
            "noise_std_m", "float", "standard deviation of the observation's Gaussian noise (m)"
        ),
        Column(
            "drop_fraction",
            "float",
            "share of the rope's nodes the observation drops (the root is always seen)",
        ),
    )

    def __post_init__(self):
        if not 0.0 <= self.noise_std_m <= MAX_NOISE_STD_M:
            noise = self.noise_std_m
            raise ValueError(f"Expected `noise_std_m` in [0, {MAX_NOISE_STD_M}] m, got {noise}.")
        if not 0.0 <= self.drop_fraction < 1.0:
            raise ValueError(f"Expected `drop_fraction` in [0, 1), got {self.drop_fraction}.")

    @classmethod
    def configured(cls, settings: dict[str, Any]) -> NodeObservation:
        for key, value in settings.items():
            finite = isinstance(value, int | float) and not isinstance(value, bool)
            if not (finite and np.isfinite(value)):
                raise ValueError(f"observation.{key} must be a finite number, got {value!r}")
            if value < 0.0:
                raise ValueError(f"observation.{key} must be >= 0.0, got {value}")
        if settings.get("noise_std_m", 0.0) > MAX_NOISE_STD_M:
            noise = settings["noise_std_m"]
            raise ValueError(f"observation.noise_std_m must be <= {MAX_NOISE_STD_M}, got {noise}")
        if settings.get("drop_fraction", 0.0) >= 1.0:
            fraction = settings["drop_fraction"]
            raise ValueError(f"observation.drop_fraction must be below 1, got {fraction}")
        return cls(**{key: float(value) for key, value in settings.items()})

    def observe(
        self,
        nodes: np.ndarray,
        rng: np.random.Generator,
        rope_length_m: float,
        root_pose: tuple[float, float, float],
    ) -> Observed:
        """Observe the rope lying at `nodes` (N + 1, D); the root is seen exactly."""
        noisy = nodes + rng.normal(0.0, self.noise_std_m, nodes.shape)
        kept = np.flatnonzero(
            (rng.random(len(nodes)) >= self.drop_fraction) | (np.arange(len(nodes)) == 0)
        )
        noisy[0] = nodes[0]  # where the root gripper holds the rope: known exactly
        observation = Observation(noisy[kept], rope_length_m, root_pose)
        return Observed(observation=observation, node_indices=kept, nodes=nodes)

    def space(self, nodes: int, dim: int) -> gymnasium.spaces.Space:
        """A Dict of ``points`` (nodes, dim), root first, zero where dropped, and ``seen``
        (1 where observed): one space whatever the drop fraction, so that swept settings
        share it."""
        from gymnasium import spaces

        points = spaces.Box(-np.inf, np.inf, (nodes, dim), np.float64)
        return spaces.Dict({"points": points, "seen": spaces.MultiBinary(nodes)})

    def encode(self, observed: Observed, nodes: int) -> dict[str, np.ndarray]:
        """`observed` as `space` holds it."""
        observation = observed.observation
        points = np.zeros((nodes, observation.dim))
        points[observed.node_indices] = observation.points
        seen = np.zeros(nodes, dtype=np.int8)
        seen[observed.node_indices] = 1
        return {"points": points, "seen": seen}


@dataclass(frozen=True)
class PlannedGrasp:
    """A grasp as a method plans it.

    Attributes
    ----------
    arm : {"root", "free"}
    index : int
        What the arm grasps: an index into ``observation.points`` (`on` "points"), or a node
        of the rope, 0 its root (`on` "rope"), for a method that plans on the rope's nodes
        rather than on the points it saw.
    yaw : float
        The gripper's yaw when it closes.
    rigid : bool
        A clamp rather than a point hold (see `sim.records.Grasp`).
    on : {"points", "rope"}
    """

    arm: str
    index: int
    yaw: float
    rigid: bool = False
    on: str = "points"

    def __post_init__(self):
        if self.on not in ("points", "rope"):
            raise ValueError(f"Expected `on` 'points' or 'rope', got {self.on!r}.")


@dataclass(frozen=True)
class Plan:
    """What a method tells the robot for one step: the arms that let go, the grasps to make
    and the paths of the moving arms (`sim.records.Motion`, waypoints (T, 3))."""

    grasps: tuple[PlannedGrasp, ...]
    motions: tuple[Motion, ...]
    releases: tuple[str, ...] = ()

    def grasp_of(self, arm: str) -> PlannedGrasp | None:
        """The grasp `arm` makes in this step, if any."""
        return next((grasp for grasp in self.grasps if grasp.arm == arm), None)


# -- the demonstration -----------------------------------------------------------------------


@dataclass(frozen=True)
class DemoStep:
    """One step of a recorded demonstration, in the world frame of the training scene.

    Attributes
    ----------
    step : Step
        What the teacher did: its grasps, releases and motions.
    grasp_index : int
        The node the step's first moving arm holds while it moves.
    nodes : (K, N + 1, 3) array
        The rope at each of the step's frames (when the arms reached each waypoint).
    tcp_positions : (A, K, 3) array
    tcp_rotations : (A, K, 3, 3) array
        The pose of each of the step's A moving arms at each frame (the order of its motions).
    final_nodes : (N + 1, 3) array
        The rope at rest after the step.
    """

    step: Step
    grasp_index: int
    nodes: np.ndarray
    tcp_positions: np.ndarray
    tcp_rotations: np.ndarray
    final_nodes: np.ndarray

    @property
    def moving_arm(self) -> str:
        return self.step.motions[0].arm


class DemonstrationError(UserError, ValueError):
    """A saved demonstration that cannot be read."""


@dataclass(frozen=True)
class Demonstration:
    """A task's recorded demonstration: its steps, and the rope's final shape (the shape
    trials are compared with). The first step's record is also read as the paper's one-step
    demonstration (`nodes`, `tcp_positions`, `tcp_rotations`, `grasp_index`)."""

    task: str
    steps: tuple[DemoStep, ...]

    @property
    def final_nodes(self) -> np.ndarray:
        return self.steps[-1].final_nodes

    @property
    def grasp_index(self) -> int:
        return self.steps[0].grasp_index

    @property
    def nodes(self) -> np.ndarray:
        return self.steps[0].nodes

    @property
    def tcp_positions(self) -> np.ndarray:
        return self.steps[0].tcp_positions[0]

    @property
    def tcp_rotations(self) -> np.ndarray:
        return self.steps[0].tcp_rotations[0]

    def save(self, path: Path, settings: dict) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {}
        layout = []
        for k, demo_step in enumerate(self.steps):
            step = demo_step.step
            layout.append(
                {
                    "releases": list(step.releases),
                    "grasps": [asdict(grasp) for grasp in step.grasps],
                    "motions": [motion.arm for motion in step.motions],
                    "grasp_index": demo_step.grasp_index,
                }
                # A step's own settling, where it has one (files of steps without keep their form).
                | ({} if step.settle_s is None else {"settle_s": step.settle_s})
            )
            for name in ("nodes", "tcp_positions", "tcp_rotations", "final_nodes"):
                arrays[f"step{k}_{name}"] = getattr(demo_step, name)
            for motion in step.motions:
                arrays[f"step{k}_{motion.arm}_waypoints"] = motion.waypoints
                arrays[f"step{k}_{motion.arm}_yaws"] = motion.yaws
        temporary = path.with_suffix(".tmp.npz")
        np.savez(
            temporary,
            allow_pickle=False,  # plain arrays, as `load` reads them
            task=self.task,
            steps=json.dumps(layout),
            settings=json.dumps(settings, sort_keys=True),
            **arrays,
        )
        temporary.replace(path)

    @classmethod
    def load(cls, path: Path) -> tuple[Demonstration, dict]:
        """The demonstration saved at `path` and its settings; DemonstrationError naming the
        file where it is not one. Files of the one-step format read as one step."""
        try:
            with np.load(path) as data:
                if "steps" not in data:
                    return _one_step_demonstration(data), json.loads(str(data["settings"]))
                steps = []
                for k, layout in enumerate(json.loads(str(data["steps"]))):
                    motions = tuple(
                        Motion(arm, data[f"step{k}_{arm}_waypoints"], data[f"step{k}_{arm}_yaws"])
                        for arm in layout["motions"]
                    )
                    step = Step(
                        releases=tuple(layout["releases"]),
                        grasps=tuple(Grasp(**grasp) for grasp in layout["grasps"]),
                        motions=motions,
                        settle_s=layout.get("settle_s"),
                    )
                    steps.append(
                        DemoStep(
                            step,
                            int(layout["grasp_index"]),
                            *(data[f"step{k}_{name}"] for name in _STEP_ARRAYS),
                        )
                    )
                demo = cls(task=str(data["task"]), steps=tuple(steps))
                return demo, json.loads(str(data["settings"]))
        except (OSError, EOFError, KeyError, TypeError, ValueError, zipfile.BadZipFile) as error:
            raise DemonstrationError(
                f"{path} is not a readable demonstration ({type(error).__name__}: {error}); "
                "delete it, and a run records the demonstration again"
            ) from None


_STEP_ARRAYS = ("nodes", "tcp_positions", "tcp_rotations", "final_nodes")


def _one_step_demonstration(data) -> Demonstration:
    """A demonstration saved before tasks had steps: the root clamped, one grasp, one path."""
    rotations = data["tcp_rotations"]
    yaws = np.unwrap(np.arctan2(rotations[:, 1, 0], rotations[:, 0, 0]))
    grasp_index = int(data["grasp_index"])
    step = Step(
        grasps=(Grasp("root", 0, 0.0, rigid=True), Grasp("free", grasp_index, float(yaws[0]))),
        motions=(Motion("free", data["tcp_positions"], yaws),),
    )
    record = DemoStep(
        step,
        grasp_index,
        data["nodes"],
        data["tcp_positions"][None],
        rotations[None],
        data["final_nodes"],
    )
    return Demonstration(task=str(data["task"]), steps=(record,))


# -- trials and rows -------------------------------------------------------------------------


@dataclass(frozen=True)
class Trial:
    """One trial of a config: a test state under one combination of the swept settings, with
    every setting it uses (and nothing else). Frozen and picklable: the sweep sends it to its
    workers.

    Attributes
    ----------
    trial_id : int
        Its id in the config: ``setting * len(states) + state_index``.
    task : str
    state : object
        The task's test state (for the paper's tasks a `grid.RopeState`).
    state_index : int
        Its index among the task's states; with `seed` it seeds the observation's noise.
    observation : object
        The observation model with its settings (`NodeObservation` by default).
    methods : tuple
        The method objects, each with its own parameters (and the RPM methods with the run's
        registration settings).
    setting : str
        The swept settings' values ("noise_std_m=0.002; lam0=0.5"), empty without a sweep.
    seed : int
    measure : RPMConfig
        The registration settings the scores measure shapes with: the config's (a sweep's
        first values), so that a score is one measure across a sweep.
    simulation : SimConfig
    config_id : str
        The fingerprint of the config (`BenchConfig.fingerprint`).
    task_settings : tuple of (name, value)
        The config's ``[task]`` settings of the task's fields (`tasks.task_of`).
    """

    trial_id: int
    task: str
    state: Any
    state_index: int
    observation: Any
    methods: tuple[Any, ...]
    setting: str = ""
    seed: int = 0
    measure: RPMConfig = field(default_factory=RPMConfig)
    simulation: SimConfig = field(default_factory=SimConfig)
    config_id: str = ""
    task_settings: tuple[tuple[str, Any], ...] = ()

    def method(self, name: str) -> Any:
        """The trial's method called `name`; KeyError naming the trial's where none is."""
        for method in self.methods:
            if method.name == name:
                return method
        known = ", ".join(method.name for method in self.methods)
        raise KeyError(f"Trial {self.trial_id} has no method {name!r}; it has {known}.")


# The columns of every row, around the task's state columns and scores (see `row_columns`).
IDENTITY_COLUMNS = (
    Column("trial_id", "int", "the trial's id: setting * states + the state's index"),
    Column("task", "str", "the task's name"),
    Column("method", "str", "the method's name (`parameters.csv` gives its settings)"),
)
SETTING_COLUMN = Column(
    "setting",
    "str",
    "the values of the config's swept settings for this trial, e.g. "
    "`noise_std_m=0.002; lam0=0.5`; empty without a sweep",
)
REGISTRATION_COLUMN = Column(
    "registration_s",
    "float",
    "the method's planning of every step: its registration (shared with the methods "
    "declaring the same one) plus its own transfer (s)",
    summary="spread",
    label="registration time",
    scale=1e3,
    unit="ms",
    digits=1,
)
EXECUTION_COLUMNS = (
    Column("ik_max_error_m", "float", "largest IK tracking error (m)"),
    Column("sim_steps", "int", "simulation steps"),
)
STATUS_COLUMNS = (
    Column(
        "status",
        "str",
        "ok, unreachable, unplannable, sim_error, error, or worker_died (the worker process "
        "died running the state; a resumed run tries it again)",
    ),
    Column("error", "str", "the error's message where status is not ok"),
    Column("wall_s", "float", "wall time of the trial (s)"),
    Column("engine", "str", "the physics engine that simulated the trial (`[simulation] engine`)"),
    Column(
        "config_id",
        "str",
        "fingerprint of the config that ran the trial (all of it but the subset of trials); "
        "a resumed run refuses rows of another",
    ),
)
TIMING_COLUMNS = ("registration_s", "wall_s")


def row_columns(
    state_columns: Sequence[Column], observation_columns: Sequence[Column], scores: Sequence[Column]
) -> tuple[Column, ...]:
    """The columns of a task's rows, in order: the trial, its state, its observation's
    settings, the swept settings, the registration time, the task's scores, the execution's
    and the status."""
    columns = (
        *IDENTITY_COLUMNS,
        *state_columns,
        *observation_columns,
        SETTING_COLUMN,
        REGISTRATION_COLUMN,
        *scores,
        *EXECUTION_COLUMNS,
        *STATUS_COLUMNS,
    )
    names = [column.name for column in columns]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise ValueError(f"Expected the row's columns to be named once each, got {twice} twice.")
    return columns


class Row(Mapping[str, Any]):
    """One row of trials.csv: a trial planned by one method; its cells by column, in order.
    A cell is None where nothing was measured (an empty CSV cell). Cells read as attributes
    too (``row.status``)."""

    __slots__ = ("_cells",)

    def __init__(self, columns: Sequence[Column], **cells: Any):
        names = [column.name for column in columns]
        unknown = sorted(set(cells) - set(names))
        if unknown:
            raise ValueError(f"Expected cells of the row's columns, got {', '.join(unknown)}.")
        cells.setdefault("status", Status.OK)
        cells.setdefault("error", "")
        object.__setattr__(self, "_cells", {name: cells.get(name) for name in names})

    def __getitem__(self, name: str) -> Any:
        return self._cells[name]

    def __iter__(self):
        return iter(self._cells)

    def __len__(self) -> int:
        return len(self._cells)

    def __getattr__(self, name: str) -> Any:
        try:
            return self._cells[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("A Row is read-only; use `replace`.")

    def __getstate__(self) -> dict:
        return self._cells

    def __setstate__(self, cells: dict) -> None:
        object.__setattr__(self, "_cells", cells)

    def __repr__(self) -> str:
        return f"Row({self._cells!r})"

    def replace(self, **cells: Any) -> Row:
        """This row with `cells` changed."""
        unknown = sorted(set(cells) - set(self._cells))
        if unknown:
            raise ValueError(f"Expected cells of the row's columns, got {', '.join(unknown)}.")
        row = Row.__new__(Row)
        object.__setattr__(row, "_cells", {**self._cells, **cells})
        return row

    def as_dict(self) -> dict[str, Any]:
        """The row as the CSV writes it."""
        return {key: "" if value is None else value for key, value in self._cells.items()}


@dataclass(frozen=True)
class TrialResult:
    """What a task scores a trial by.

    Attributes
    ----------
    trial : Trial
    demonstration : Demonstration
    observed : tuple of Observed
        The observation before each step that was planned.
    plans : tuple of Step
        Each planned step as sent to the robot (grasps on rope nodes).
    execution : Execution or None
        The simulation's record; None where no step was executed (an unplannable first step).
    """

    trial: Trial
    demonstration: Demonstration
    observed: tuple[Observed, ...]
    plans: tuple[Step, ...]
    execution: Execution | None


@dataclass(frozen=True)
class Scores:
    """A task's scores of one trial: the values of its score columns, and why they are not
    all measured where a measurement failed (the row's status is then `error`)."""

    values: Mapping[str, Any]
    error: str = ""


register_observation(NodeObservation)
