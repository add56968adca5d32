"""Benchmark configs: TOML files describing a sweep, validated completely before any work.

A config has the sections below; every key is optional and defaults to the paper's benchmark.

```toml
[run]            task, methods, seed, trials (a subset of trial ids), plugins (modules or
                 Python files, relative to the config, that register plug-ins)
[grid]           p0_x_m, p0_y_m, theta0_deg, l0_m, theta_c_deg: a list, or {start, stop, step}
[demonstration]  frames
[observation]    model (a registered observation model; default the task's) and its
                 settings, which the model parses: the nodes' noise_std_m and drop_fraction;
                 the camera's depth_noise, voxel_m and [observation.camera] placement
                 ("overhead", "oblique"; or position and target, in the root frame), width,
                 height, fov_deg
[registration]   the fields of tsmrpm.RPMConfig
[simulation]     the fields of sim.config.SimConfig (engine: a registered engine, default
                 pybullet); [simulation.rope] those of RopeConfig
[task]           the task's own fields (its `settings_of`), set, not swept
[methods.NAME]   a method's own fields (e.g. [methods.tps-rpm] anchored = true)
```

A setting in [observation], [registration] or a [methods.NAME] table is swept by
``key = { sweep = [a, b] }``, or by the bare list ``key = [a, b]`` where the setting's value is
not itself a list: every combination of the swept values crosses the task's states. A setting
whose value is a list takes a bare list as its value (``start_pruning = []``, exhaustive
starts) and is swept only by the explicit form. A method's settings dataclass (CPD's `config`)
is a table of its own, ``[methods.cpd.config]``, whose settings sweep alike.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tsmrpm_bench.engines import DEFAULT_ENGINE, ENGINES
from tsmrpm_bench.errors import UserError
from tsmrpm_bench.grid import StateGrid
from tsmrpm_bench.methods import METHODS
from tsmrpm_bench.paper import table as paper
from tsmrpm_bench.plugins import PluginError, hook, load_plugins
from tsmrpm_bench.records import OBSERVATIONS, Trial
from tsmrpm_bench.sim.config import RopeConfig, SimConfig
from tsmrpm_bench.tasks import TASKS, RopeTask, Task, configured_task

from tsmrpm import RPMConfig


class ConfigError(UserError, ValueError):
    """A config that cannot be used; the message names the file and the key."""


# Bounds on what a config may ask for, checked before anything is allocated.
MAX_AXIS_VALUES = 10_000  # values of one grid axis
MAX_GRID_STATES = 1_000_000  # states of the grid (the paper's has 7350): days on one machine
MAX_DEMO_FRAMES = 1_000  # frames of the demonstration (the paper's has 10)
WORKSPACE_HALF_WIDTH_M = 0.5  # P0 lies in the table's 1.0 m x 1.0 m workspace (assets/table)
MAX_SEED = 2**63 - 1
MAX_SETTINGS = 1_000  # combinations of swept settings
# Settings a config may sweep (list several values), crossed with the grid like its axes.
SWEEPABLE_SECTIONS = ("observation", "registration")
SWEEP = "sweep"  # `key = { sweep = [a, b] }`: the explicit form of a sweep


@dataclass(frozen=True)
class BenchConfig:
    """A validated benchmark config (see the module docstring for the file format). It holds
    plain data (names and settings); `trial` makes the frozen trial records."""

    task: str = paper.TASK
    methods: tuple[str, ...] = paper.METHODS
    seed: int = 0
    trials: tuple[int, ...] | None = None
    plugins: tuple[str, ...] = ()
    grid: StateGrid = field(default_factory=StateGrid)
    demo_frames: int = 10
    observation: Any = field(default_factory=lambda: TASKS.get(paper.TASK).observation_model())
    registration: RPMConfig = field(default_factory=RPMConfig)
    simulation: SimConfig = field(default_factory=SimConfig)
    method_settings: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    sweep: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    task_settings: tuple[tuple[str, Any], ...] = ()

    # A sweep lists settings ("observation.noise_std_m", "registration.lam0",
    # "methods.tps-rpm.anchored", ...) with their values; the fields above hold each swept
    # setting's first value. Trials cross the task's states with every combination of the
    # values: trial_id = setting * len(states) + state index, so without a sweep a trial's id
    # is its state's index (for the paper's tasks, in the grid).

    # The config is frozen: what derives from it is computed once (every row asks for it),
    # and not pickled: a worker derives it again once it has loaded the run's plug-ins. The
    # observation model travels as its name and settings, since a plug-in file's class cannot
    # be unpickled before its plug-in is loaded.
    def __getstate__(self) -> dict:
        state = {k: v for k, v in self.__dict__.items() if k not in ("settings", "states")}
        model = self.observation
        fields = {f.name: getattr(model, f.name) for f in dataclasses.fields(model)}
        state["observation"] = (type(model).name, fields)
        return state

    def __setstate__(self, state: dict) -> None:
        load_plugins(state["plugins"])
        name, fields = state["observation"]
        self.__dict__.update(state, observation=OBSERVATIONS.get(name)(**fields))

    @functools.cached_property
    def settings(self) -> tuple[dict[str, Any], ...]:
        """Every combination of the swept values, {setting: value}, in trial-id order; one
        empty combination without a sweep."""
        keys = [key for key, _ in self.sweep]
        return tuple(dict(zip(keys, values, strict=True)) for values in
                     itertools.product(*(values for _, values in self.sweep)))  # fmt: skip

    @functools.cached_property
    def states(self) -> Sequence[Any]:
        """The task's test states, in trial-id order."""
        return self.task_object.states(self.grid, self.seed)

    @property
    def task_object(self) -> Task:
        """The task, with its ``[task]`` settings."""
        return configured_task(self.task, self.task_settings)

    def trial_count(self) -> int:
        """Trials of the whole config: states times setting combinations."""
        return len(self.states) * math.prod(len(values) for _, values in self.sweep)

    def trial_ids(self) -> list[int]:
        """The trial ids this config runs, ascending: `trials` (state indices; default all)
        under every setting combination."""
        states = self.trials if self.trials is not None else range(len(self.states))
        size = len(self.states)
        return [setting * size + state for setting in range(len(self.settings)) for state in states]

    def trial(self, trial_id: int) -> Trial:
        """The frozen record of trial `trial_id`: its state, and every setting it uses."""
        if not 0 <= trial_id < self.trial_count():
            raise ValueError(f"Expected `trial_id` in [0, {self.trial_count()}), got {trial_id}.")
        setting, state_index = divmod(trial_id, len(self.states))
        values = self.settings[setting]
        sections: dict[str, dict[str, Any]] = {"observation": {}, "registration": {}}
        for key, value in values.items():
            section, name = key.split(".", 1)
            if section in sections:
                sections[section][name] = value
        registration = dataclasses.replace(self.registration, **sections["registration"])
        return Trial(
            trial_id=trial_id,
            task=self.task,
            state=self.states[state_index],
            state_index=state_index,
            observation=dataclasses.replace(self.observation, **sections["observation"]),
            methods=tuple(self.method(name, registration, values) for name in self.methods),
            setting="; ".join(f"{key.split('.', 1)[1]}={value}" for key, value in values.items()),
            seed=self.seed,
            measure=self.registration,
            simulation=self.simulation,
            config_id=self.fingerprint(),
            task_settings=self.task_settings,
        )

    def method(
        self, name: str, registration: RPMConfig | None = None, values: dict | None = None
    ) -> Any:
        """The method `name` with its parameters: its ``[methods.NAME]`` table, the swept
        `values` of a trial, and for a method with an `rpm` field the `registration` settings
        (default the config's)."""
        own = dict(dict(self.method_settings).get(name, ()))
        prefix = f"methods.{name}."
        for key, value in (values or {}).items():
            if key.startswith(prefix):
                field_name, _, inner = key.removeprefix(prefix).partition(".")
                own[field_name] = {**own.get(field_name, {}), inner: value} if inner else value
        method: object = METHODS.get(name)
        if not dataclasses.is_dataclass(method) or isinstance(method, type):
            raise TypeError(f"Expected the method {name!r} to be a dataclass, got {method!r}.")
        if "rpm" in {f.name for f in dataclasses.fields(method)}:
            own["rpm"] = registration or self.registration
        return with_settings(method, own)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for run.json), every value resolved; the observation's settings at the
        top level; `method_settings` and `sweep` only where there are some."""
        data = _plain(dataclasses.asdict(self))
        data.update(data.pop("observation"))
        model = type(self.observation)
        if model is not TASKS.get(self.task).observation_model:
            data["observation_model"] = model.name
        for optional in ("method_settings", "sweep", "task_settings"):
            if not data[optional]:
                del data[optional]
        if data["simulation"]["engine"] == DEFAULT_ENGINE:  # as configs before engines had it
            del data["simulation"]["engine"]
        return data

    def fingerprint(self) -> str:
        """16 hex digits naming everything a row depends on (all but the `trials` subset):
        every row carries it as `config_id`, so a resumed run recognises rows of another."""
        return self._fingerprint

    @functools.cached_property
    def _fingerprint(self) -> str:
        data = {key: value for key, value in self.to_dict().items() if key != "trials"}
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BenchConfig:
        """The inverse of `to_dict` (e.g. the config saved in a run's run.json). The
        config's plug-ins are imported first, since their tasks and methods name the rest;
        PluginError where one cannot load."""
        plugins = tuple(data.get("plugins", ()))
        load_plugins(plugins)
        simulation = dict(data["simulation"])
        rope = RopeConfig(**simulation.pop("rope"))
        for name in ("root_arm_base", "free_arm_base"):
            simulation[name] = tuple(simulation[name])
        named = data.get("observation_model")
        model = OBSERVATIONS.get(named) if named else TASKS.get(data["task"]).observation_model
        observation = model(**{f.name: _tupled(data[f.name]) for f in dataclasses.fields(model)
                               if f.name in data})  # fmt: skip
        return cls(
            task=data["task"],
            methods=tuple(data["methods"]),
            seed=data["seed"],
            trials=None if data["trials"] is None else tuple(data["trials"]),
            plugins=plugins,
            grid=StateGrid(**{name: tuple(values) for name, values in data["grid"].items()}),
            demo_frames=data["demo_frames"],
            observation=observation,
            registration=RPMConfig(**data["registration"]),
            simulation=SimConfig(rope=rope, **simulation),
            method_settings=tuple(
                (name, tuple((key, value) for key, value in settings))
                for name, settings in data.get("method_settings", ())
            ),
            sweep=tuple(
                (key, tuple(_deep_tupled(v) for v in values))
                for key, values in data.get("sweep", ())
            ),
            task_settings=tuple((key, value) for key, value in data.get("task_settings", ())),
        )


def _tupled(value):
    """A list from JSON as the tuple a frozen record holds (a camera's position)."""
    return tuple(value) if isinstance(value, list) else value


def _deep_tupled(value):
    """Lists from JSON, at every depth, as the tuples a swept value was (start_pruning's)."""
    return tuple(_deep_tupled(v) for v in value) if isinstance(value, list) else value


_SECTIONS = {
    "run": {"task", "methods", "seed", "trials", "plugins"},
    "grid": {"p0_x_m", "p0_y_m", "theta0_deg", "l0_m", "theta_c_deg"},
    "demonstration": {"frames"},
    "observation": None,  # `model` and the model's settings (checked by the model)
    "registration": {f.name for f in dataclasses.fields(RPMConfig)},
    "simulation": {f.name for f in dataclasses.fields(SimConfig)},
    "methods": None,  # a table per method: its own fields (checked by `_methods`)
    "task": None,  # the task's own fields (checked by the task's `settings_of`)
}


def load_config(path: str | Path) -> BenchConfig:
    """Read and validate a config file; raises ConfigError naming the path and the key."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            data = tomllib.load(file)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ConfigError(f"{path}: cannot read it as TOML ({error})") from None
    return parse_config(data, str(path), base=path.resolve().parent)


def parse_config(data: dict, source: str = "<config>", base: Path | None = None) -> BenchConfig:
    """Validate TOML data (as from tomllib) into a BenchConfig; plug-in files are relative to
    `base` (the config file's folder; default the working directory)."""
    _check_keys(data, source)
    plugins = _plugins(data.get("run", {}), source, base or Path.cwd())
    run = _run(data.get("run", {}), source)
    task_settings = _task_settings(data.get("task", {}), run.get("task", BenchConfig.task), source)
    task = configured_task(run.get("task", BenchConfig.task), task_settings)
    simulation = _simulation(data.get("simulation", {}), source, task_simulation(task))
    grid = _grid(data.get("grid", {}), source, simulation.rope.length_m)
    sweep: list = []
    model, table = _observation_model(data.get("observation", {}), source, task)
    observation = _swept("observation", table, source, sweep, model)
    registration = _swept("registration", data.get("registration", {}), source, sweep)
    method_settings = _methods(
        data.get("methods", {}), run.get("methods", BenchConfig.methods), source, sweep
    )
    config = BenchConfig(
        **run,
        plugins=plugins,
        grid=grid,
        **_demonstration(data.get("demonstration", {}), source),
        observation=_model_settings(model, observation, source),
        registration=_dataclass(RPMConfig, registration, source, "registration"),
        simulation=simulation,
        method_settings=method_settings,
        sweep=tuple(sweep),
        task_settings=task_settings,
    )
    engine = ENGINES.get(config.simulation.engine)
    if config.simulation.rope.segments > engine.max_segments:
        raise ConfigError(
            f"{source}: simulation.rope.segments is {config.simulation.rope.segments}; the "
            f"{engine.name} engine keeps at most {engine.max_segments} right"
            + "".join(
                f"; {other.name} takes up to {other.max_segments}"
                for other in map(ENGINES.get, ENGINES.names())
                if other.max_segments >= config.simulation.rope.segments
            )  # fmt: skip
        )
    if config.observation.needs_scene and not engine.renders:
        raise ConfigError(
            f"{source}: the {config.observation.name} observation renders the scene, which the "
            f"{engine.name} engine's scene does not: observe the nodes, or run on an engine "
            "that renders"
        )
    states = len(config.states)
    if config.trials is not None and max(config.trials) >= states:
        raise ConfigError(
            f"{source}: run.trials has id {max(config.trials)}, but the task has {states} "
            f"states (ids 0 to {states - 1})"
        )
    combinations = math.prod(len(values) for _, values in sweep)
    if combinations > MAX_SETTINGS or combinations * states > MAX_GRID_STATES:
        raise ConfigError(
            f"{source}: the swept settings make {combinations} combinations, "
            f"{combinations * states} trials with the states; at most {MAX_SETTINGS} and "
            f"{MAX_GRID_STATES}"
        )
    for setting in range(len(config.settings)) if sweep else ():  # each must make a trial
        try:
            config.trial(setting * states)
        except ValueError as error:
            values = config.settings[setting]
            shown = "; ".join(f"{key}={value}" for key, value in values.items())
            raise ConfigError(f"{source}: the swept setting {shown}: {error}") from None
    return config


def _swept(section: str, table: dict, source: str, sweep: list, model=None) -> dict:
    """`table` with each swept setting replaced by its first value; the sweeps of several
    values, each value checked on its own, appended to `sweep` as ("section.key", values)."""
    lists = _list_valued(RPMConfig()) if section == "registration" else set()
    scalars = _first_values(table, lists, source, section)

    def check(key, item):
        if section == "observation":
            return getattr(_model_settings(model, {**scalars, key: item}, source), key)
        # beside the section's other settings (their first values)
        return getattr(_dataclass(RPMConfig, {**scalars, key: item}, source, section), key)

    _sweep_lists(section, table, check, source, sweep, lists)
    return scalars


def _list_valued(defaults: object) -> set[str]:
    """The fields of the dataclass instance `defaults` whose value is itself a list (a tuple):
    there a bare list is the value, and only ``{ sweep = [...] }`` sweeps it."""
    return {f.name for f in dataclasses.fields(defaults)  # type: ignore[arg-type]
            if isinstance(getattr(defaults, f.name), tuple)}  # fmt: skip


def _sweep_values(value, list_valued: bool, source: str, key: str) -> list | None:
    """The values a setting sweeps, or None for a single value. ``{ sweep = [a, b] }`` is a
    sweep; so is a bare list ``[a, b]`` of a setting whose value is not itself a list."""
    if isinstance(value, dict) and set(value) == {SWEEP}:
        values = value[SWEEP]
        if not isinstance(values, list):
            raise ConfigError(f"{source}: {key}'s sweep must be a list of values, got {values!r}")
        return values
    if isinstance(value, list) and not list_valued:
        return value
    return None


def _first_values(table: dict, lists: set[str], source: str, section: str) -> dict:
    """`table` with each swept setting replaced by its first value."""
    first = {}
    for key, value in table.items():
        values = _sweep_values(value, key in lists, source, f"{section}.{key}")
        first[key] = values[0] if values else value
    return first


def _sweep_lists(
    section: str, table: dict, check, source: str, sweep: list, lists: set[str]
) -> None:
    """Append each sweep of several values in `table`, every value `check(key, value)`ed on
    its own, to `sweep` as ("section.key", values); a sweep of 1 is a single value."""
    for key, value in table.items():
        values = _sweep_values(value, key in lists, source, f"{section}.{key}")
        if values is None:
            continue
        if not values or len(values) > MAX_AXIS_VALUES:
            raise ConfigError(
                f"{source}: {section}.{key} must list 1 to {MAX_AXIS_VALUES} values, got "
                f"{len(values)}"
            )
        checked = [check(key, item) for item in values]
        if len(set(checked)) != len(checked):  # 0 and 0.0, 1 and 1.0 are one value
            raise ConfigError(f"{source}: {section}.{key} lists a value twice")
        if len(values) > 1:
            sweep.append((f"{section}.{key}", tuple(checked)))


# A method's fields that a config does not set: its name, and `rpm`, which [registration] sets.
_UNSET_METHOD_FIELDS = ("name", "rpm")


def _methods(tables: dict, methods, source: str, sweep: list) -> tuple:
    """The [methods.NAME] tables: each method's own settings (scalars; a list of several
    values is swept, as "methods.NAME.key"), checked against the method's fields."""
    settings: list[tuple[str, tuple[tuple[str, Any], ...]]] = []
    for name, table in tables.items():
        section = f"methods.{name}"
        if name not in methods:
            raise ConfigError(
                f"{source}: [{section}] sets a method the run does not use; run.methods is "
                f"{', '.join(methods)}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        method: object = METHODS.get(name)  # a dataclass, whose fields are its parameters
        if not dataclasses.is_dataclass(method):
            raise ConfigError(f"{source}: [{section}]: the method {name!r} has no fields to set")
        settable = {f.name for f in dataclasses.fields(method)} - set(_UNSET_METHOD_FIELDS)
        for key in table:
            if key not in settable:
                raise ConfigError(
                    f"{source}: unknown key '{key}' in [{section}]; the method's settings are "
                    f"{', '.join(sorted(settable)) or 'none'}"
                )
        lists = _list_valued(method)
        nested = {f.name: getattr(method, f.name) for f in dataclasses.fields(method)
                  if dataclasses.is_dataclass(getattr(method, f.name))}  # fmt: skip
        scalars = _first_values(table, lists | set(nested), source, section)
        for key in set(scalars) & set(nested):  # a settings table's own first values
            if isinstance(scalars[key], dict):
                scalars[key] = _first_values(
                    scalars[key], _list_valued(nested[key]), source, f"{section}.{key}"
                )
        own = _method_fields(method, scalars, source, section)

        def check(key, item, method=method, scalars=scalars, section=section):
            return _method_fields(method, {**scalars, key: item}, source, section)[key]

        _sweep_lists(section, table, check, source, sweep, lists | set(nested))
        for key in sorted(set(table) & set(nested)):  # [methods.NAME.FIELD]: a dataclass

            def check_nested(inner, item, method=method, scalars=scalars, key=key,
                             section=section):  # fmt: skip
                values = {**scalars, key: {**scalars[key], inner: item}}
                return _method_fields(method, values, source, section)[key][inner]

            _sweep_lists(f"{section}.{key}", table[key], check_nested, source, sweep,
                         _list_valued(nested[key]))  # fmt: skip
        settings.append((name, tuple(sorted(own.items()))))
    return tuple(settings)


def _method_fields(method, table: dict, source: str, section: str) -> dict:
    """`table`'s values checked as the method's fields (by the type of their values on the
    registered method; a settings dataclass such as CPD's `config` from its own table), and
    the method made with them (its own checks)."""
    values: dict[str, Any] = {}
    for key, value in table.items():
        default = getattr(method, key)
        if dataclasses.is_dataclass(default):
            if not isinstance(value, dict):
                raise ConfigError(
                    f"{source}: {section}.{key} must be a table ([{section}.{key}]) of "
                    f"{', '.join(f.name for f in dataclasses.fields(default))}"
                )
            _dataclass(type(default), value, source, f"{section}.{key}")
            values[key] = {name: _checked(getattr(default, name), item, source,
                                          f"{section}.{key}.{name}")
                           for name, item in value.items()}  # fmt: skip
            continue
        if not isinstance(default, bool | int | float | str | tuple):
            raise ConfigError(
                f"{source}: {section}.{key} is a {type(default).__name__}, which a config "
                "does not set"
            )
        values[key] = _checked(default, value, source, f"{section}.{key}")
    try:
        with_settings(method, values)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{source}: [{section}] {error}") from None
    return values


def with_settings(method: Any, settings: dict[str, Any]) -> Any:
    """`method` with its fields set from `settings`; a settings dataclass field (CPD's
    `config`) takes a dict of its own fields."""
    values = {key: dataclasses.replace(getattr(method, key), **value)
              if isinstance(value, dict) and dataclasses.is_dataclass(getattr(method, key))
              else value for key, value in settings.items()}  # fmt: skip
    return dataclasses.replace(method, **values) if values else method


def _task_settings(table: dict, name: str, source: str) -> tuple[tuple[str, Any], ...]:
    """The [task] table: the task's own settings (`settings_of`), set, not swept (its
    demonstration is recorded once per run)."""
    task = TASKS.get(name)
    for key, value in table.items():
        if _sweep_values(value, False, source, f"task.{key}") is not None:
            raise ConfigError(
                f"{source}: task.{key} lists several values; a task's settings are set, not "
                "swept (its demonstration is recorded once per run): one config per value"
            )
    try:
        settings = hook(task, "settings_of", RopeTask)(table)
        hook(task, "configured", RopeTask)(settings)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{source}: {error}") from None
    return tuple(sorted(settings.items()))


def _check_keys(data: dict, source: str) -> None:
    for section, values in data.items():
        if section not in _SECTIONS:
            raise ConfigError(
                f"{source}: unknown section [{section}]; expected one of "
                f"{', '.join(sorted(_SECTIONS))}"
            )
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        known = _SECTIONS[section]
        if known is None:
            continue
        for key in values:
            if key not in known:
                raise ConfigError(f"{source}: unknown key '{key}' in [{section}]")


def _plugins(run: dict, source: str, base: Path) -> tuple[str, ...]:
    """The plug-ins of [run] plugins, imported now (so that their names check); files as
    absolute paths, so that workers anywhere import the same ones."""
    plugins = run.get("plugins", [])
    if not isinstance(plugins, list) or not all(isinstance(p, str) and p for p in plugins):
        raise ConfigError(f"{source}: run.plugins must be a list of module names or .py paths")
    resolved = tuple(str((base / p).resolve()) if p.endswith(".py") else p for p in plugins)
    try:
        load_plugins(resolved)
    except PluginError as error:
        raise ConfigError(f"{source}: run.plugins: {error}") from None
    return resolved


def _run(run: dict, source: str) -> dict[str, Any]:
    settings: dict[str, Any] = {}
    if "task" in run:
        settings["task"] = _choice(run["task"], tuple(TASKS.names()), source, "run.task")
    if "methods" in run:
        methods = run["methods"]
        if not isinstance(methods, list) or not methods:
            raise ConfigError(f"{source}: run.methods must be a non-empty list of method names")
        for method in methods:
            _choice(method, tuple(METHODS.names()), source, "run.methods")
        if len(set(methods)) != len(methods):
            raise ConfigError(f"{source}: run.methods lists a method twice")
        settings["methods"] = tuple(methods)
    if "seed" in run:
        settings["seed"] = _integer(run["seed"], source, "run.seed", 0, MAX_SEED)
    if "trials" in run:
        trials = run["trials"]
        if not isinstance(trials, list) or not trials:
            raise ConfigError(f"{source}: run.trials must be a non-empty list of trial ids")
        ids = [_integer(t, source, "run.trials", minimum=0) for t in trials]
        if len(set(ids)) != len(ids):
            raise ConfigError(f"{source}: run.trials lists a trial id twice")
        settings["trials"] = tuple(sorted(ids))
    return settings


def _demonstration(demo: dict, source: str) -> dict[str, Any]:
    if "frames" not in demo:
        return {}
    frames = _integer(demo["frames"], source, "demonstration.frames", 2, MAX_DEMO_FRAMES)
    return {"demo_frames": frames}


def _observation_model(table: dict, source: str, task) -> tuple[type, dict]:
    """The [observation] model (default the task's) and its settings as the model's fields
    (`settings_of`)."""
    table = dict(table)
    name = table.pop("model", None)
    if name is None:
        model = task.observation_model
    elif name not in OBSERVATIONS.names():
        raise ConfigError(
            f"{source}: observation.model must be one of {', '.join(OBSERVATIONS.names())}, "
            f"got {name!r}"
        )
    else:
        model = OBSERVATIONS.get(name)
    try:
        return model, model.settings_of(table)
    except ValueError as error:
        others = [other.name for other in map(OBSERVATIONS.get, OBSERVATIONS.names())
                  if other is not model and _knows(other, table)]  # fmt: skip
        hint = f"; [observation] needs observation.model = '{others[0]}'" if others else ""
        raise ConfigError(f"{source}: {error}{hint}") from None


def _knows(model, table: dict) -> bool:
    """Whether the observation `model` takes every key of `table`."""
    try:
        model.settings_of(table)
    except ValueError:
        return False
    return True


def _model_settings(model, table: dict, source: str):
    """The observation model with `table`'s settings (`configured`); ConfigError naming the
    one that is out of range or of the wrong type."""
    try:
        return model.configured(table)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{source}: {error}") from None


def task_simulation(task: Task) -> SimConfig:
    """The task's own rope and layout (its `simulation`)."""
    return task.simulation


def _simulation(table: dict, source: str, defaults: SimConfig) -> SimConfig:
    """``[simulation]`` over the task's `defaults`."""
    simulation = dict(table)
    if "engine" in simulation:
        _choice(simulation["engine"], tuple(ENGINES.names()), source, "simulation.engine")
    rope = simulation.pop("rope", {})
    if not isinstance(rope, dict):
        raise ConfigError(f"{source}: [simulation.rope] must be a table")
    _check_engine_settings(
        simulation.get("engine", defaults.engine),
        [*simulation, *(f"rope.{key}" for key in rope)],
        source,
    )
    rope = _dataclass(RopeConfig, rope, source, "simulation.rope", **_fields(defaults.rope))
    others = {k: v for k, v in _fields(defaults).items() if k != "rope"}
    return _dataclass(SimConfig, simulation, source, "simulation", rope=rope, **others)


def _check_engine_settings(engine: str, keys: list[str], source: str) -> None:
    """Refuse a setting of [simulation] that only another engine uses."""
    chosen = ENGINES.get(engine)
    for name in ENGINES.names():
        other = ENGINES.get(name)
        for key in keys:
            if other is not chosen and key in other.own_settings and key not in chosen.own_settings:
                raise ConfigError(
                    f"{source}: simulation.{key} is a setting of the {other.name} engine, and "
                    f"this config's engine is {chosen.name}"
                )


def _fields(record: Any) -> dict[str, Any]:
    return {f.name: getattr(record, f.name) for f in dataclasses.fields(record)}


def _grid(table: dict, source: str, rope_length_m: float) -> StateGrid:
    axes = {}
    for name, value in table.items():
        key = f"grid.{name}"
        if isinstance(value, dict):
            values = _range(value, source, key)
        elif isinstance(value, list) and value:
            if len(value) > MAX_AXIS_VALUES:
                raise ConfigError(
                    f"{source}: {key} lists {len(value)} values; at most {MAX_AXIS_VALUES}"
                )
            values = tuple(_number(v, source, key) for v in value)
        else:
            raise ConfigError(f"{source}: {key} must be a non-empty list or {{start, stop, step}}")
        if len(set(values)) != len(values):
            raise ConfigError(f"{source}: {key} lists a value twice")
        axes[name] = values
    size = math.prod(len(values) for values in {**_DEFAULT_AXES, **axes}.values())
    if size > MAX_GRID_STATES:
        raise ConfigError(
            f"{source}: the grid has {size} states; at most {MAX_GRID_STATES} (fewer values "
            "on its axes, or several configs)"
        )
    grid = StateGrid(**axes)
    for key, bounds in _AXIS_BOUNDS.items():
        low, high = bounds(rope_length_m)
        for value in getattr(grid, key):
            if not low <= value <= high:
                raise ConfigError(f"{source}: grid.{key} must lie in [{low}, {high}], got {value}")
    for value in grid.l0_m:
        if not 0 < value < rope_length_m:
            raise ConfigError(
                f"{source}: grid.l0_m must lie strictly between 0 and the rope length "
                f"{rope_length_m} m, got {value}"
            )
    for value in grid.theta_c_deg:
        if not 0 < value <= 180:
            raise ConfigError(f"{source}: grid.theta_c_deg must lie in (0, 180], got {value}")
    return grid


_DEFAULT_AXES: dict[str, tuple[float, ...]] = dataclasses.asdict(StateGrid())
_AXIS_BOUNDS = {
    "p0_x_m": lambda _: (-WORKSPACE_HALF_WIDTH_M, WORKSPACE_HALF_WIDTH_M),
    "p0_y_m": lambda _: (-WORKSPACE_HALF_WIDTH_M, WORKSPACE_HALF_WIDTH_M),
    "theta0_deg": lambda _: (-180.0, 180.0),
}


def _range(value: dict, source: str, key: str) -> tuple[float, ...]:
    """The values of a {start, stop, step} axis, counted before any is made."""
    unknown = set(value) - {"start", "stop", "step"}
    if unknown or len(value) != 3:
        raise ConfigError(f"{source}: {key} must be a list or {{start, stop, step}}")
    start, stop, step = (_number(value[k], source, f"{key}.{k}") for k in ("start", "stop", "step"))
    if step <= 0 or stop < start:
        raise ConfigError(
            f"{source}: {key} needs step > 0 and stop >= start, got start={start}, "
            f"stop={stop}, step={step}"
        )
    steps = (stop - start) / step
    if not steps < MAX_AXIS_VALUES:
        raise ConfigError(
            f"{source}: {key} has more than {MAX_AXIS_VALUES} values (start={start}, "
            f"stop={stop}, step={step}); at most {MAX_AXIS_VALUES}"
        )
    count = int(np.floor(steps + 1e-9)) + 1
    return tuple(round(start + k * step, 12) for k in range(count))


def _dataclass(cls, table: dict, source: str, section: str, **extra):
    known = {f.name for f in dataclasses.fields(cls)}
    for key in table:
        if key not in known:
            raise ConfigError(f"{source}: unknown key '{key}' in [{section}]")
    defaults = cls()
    values = dict(extra)
    for name, value in table.items():
        values[name] = _checked(getattr(defaults, name), value, source, f"{section}.{name}")
    try:
        return cls(**values)
    except ValueError as error:
        raise ConfigError(f"{source}: [{section}] {error}") from None


def _checked(default, value, source: str, key: str):
    """`value` checked against the type of the field's `default` (bool, int, float, a tuple
    of numbers or of such tuples, str; anything else as it is)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {key} must be true or false, got {value!r}")
    elif isinstance(default, int):
        value = _integer(value, source, key)
    elif isinstance(default, float):
        value = _number(value, source, key)
    elif isinstance(default, tuple):
        value = _sequence(default, value, source, key)
    elif isinstance(default, str) and not isinstance(value, str):
        raise ConfigError(f"{source}: {key} must be a string, got {value!r}")
    return value


def _sequence(default: tuple, value, source: str, key: str) -> tuple:
    """A list as the tuple its field holds: of numbers, as many as `default` has (where it has
    some), or of such tuples, any number of them (`start_pruning`'s stages)."""
    if default and isinstance(default[0], tuple):
        if not isinstance(value, list):
            raise ConfigError(f"{source}: {key} must be a list of lists, got {value!r}")
        return tuple(_sequence(default[0], item, source, key) for item in value)
    if not isinstance(value, list) or (default and len(value) != len(default)):
        size = f"{len(default)} " if default else ""
        raise ConfigError(f"{source}: {key} must be a list of {size}numbers, got {value!r}")
    return tuple(_number(v, source, key) for v in value)


def _number(
    value, source: str, key: str, minimum: float | None = None, maximum: float | None = None
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise ConfigError(f"{source}: {key} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{source}: {key} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{source}: {key} must be <= {maximum}, got {value}")
    return float(value)


def _integer(
    value, source: str, key: str, minimum: int | None = None, maximum: int | None = None
) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{source}: {key} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{source}: {key} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{source}: {key} must be <= {maximum}, got {value}")
    return value


def _choice(value, choices: tuple[str, ...], source: str, key: str) -> str:
    if value not in choices:
        raise ConfigError(f"{source}: {key} must be one of {', '.join(choices)}, got {value!r}")
    return value


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
