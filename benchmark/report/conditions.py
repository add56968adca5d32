"""A run's conditions: how its config differs from its task's reference (for the paper's
tasks, configs/paper.toml: `paper.table.PAPER`), what its registration times hold, and the
provenance of its rows.
"""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd
from tsmrpm_bench.config import BenchConfig, with_settings
from tsmrpm_bench.methods import METHODS, MethodDefaults, method_label
from tsmrpm_bench.plugins import hook
from tsmrpm_bench.run_folder import git_commit
from tsmrpm_bench.tasks import TASKS, RopeTask, Task

from tsmrpm import RPMConfig

# The config file's names of the keys BenchConfig.to_dict writes otherwise.
_CONFIG_KEYS = {
    "task": "run.task",
    "methods": "run.methods",
    "seed": "run.seed",
    "plugins": "run.plugins",
    "trials": "run.trials",
    "demo_frames": "demonstration.frames",
}


@dataclasses.dataclass(frozen=True)
class Conditions:
    """How a run ran, against its task's reference (`Task.reference`).

    Attributes
    ----------
    differences : tuple of str
        Every setting of the run's config that differs from the reference config's, as
        "observation.noise_std_m = 0.003 (paper.toml: 0.0)"; the subset of states is not one
        (the table's states column and its note give it).
    reference_left_out : str
        Why the reference's published rows are not shown ("" where the run's conditions are
        the reference's and they are, or where the task has no reference).
    registration_note : str
        What the methods' registration times hold, true of this run.
    swept_registration : bool
        Whether registration settings are swept (the distortion then measures with the
        first listed ones).
    shared_registration : bool
        Whether every method of a trial plans from one shared registration and registers
        nothing more, so that their registration times differ only by their transfer.
    """

    differences: tuple[str, ...] = ()
    reference_left_out: str = ""
    registration_note: str = ""
    swept_registration: bool = False
    shared_registration: bool = False


def run_conditions(
    config: BenchConfig | None, trials: pd.DataFrame, task: Task | None = None
) -> Conditions:
    """The run's `config` (run.json's; None where the folder has none) against its `task`'s
    reference (default: the config's task, else the rows'), with the rows it wrote."""
    if task is None:
        task = config.task_object if config else TASKS.get(str(trials["task"].iloc[0]))
    reference = hook(task, "reference", RopeTask)
    if config is None:
        left_out = ""
        if reference is not None:
            reason = reference.without_run_json(str(trials["task"].iloc[0]))
            left_out = f"{reference.rows_name.capitalize()} are left out: {reason}."
        return Conditions(
            differences=("unknown: the folder has no readable run.json",),
            reference_left_out=left_out,
            registration_note=registration_note(None, trials),
        )
    note = registration_note(config, trials)
    shared = note.startswith("The methods share one registration")
    swept = any(key.startswith("registration.") for key, _ in config.sweep)
    if reference is None:
        return Conditions((), "", note, swept, shared)
    reasons = reference.left_out(config, set(trials["method"]))
    differences = config_differences(config, reference.config(), Path(reference.file).name)
    if reasons and config.trials is not None:  # else the table's subset note says it
        differences.insert(
            0, f"run.trials = {len(config.trials)} of the {len(config.states)} states"
        )
    left_out = f"{reference.rows_name.capitalize()} are left out: {'; '.join(reasons)}."
    return Conditions(tuple(differences), left_out if reasons else "", note, swept, shared)


def changed_method_settings(config: BenchConfig, name: str) -> dict:
    """The [methods.NAME] settings of `config` that differ from the method's defaults."""
    method = METHODS.get(name)
    return {
        key: value
        for key, value in dict(config.method_settings).get(name, ())
        if with_settings(method, {key: value}) != method
    }


def config_differences(
    config: BenchConfig, reference: BenchConfig, name: str = "paper.toml"
) -> list[str]:
    """Every setting of `config` that differs from the `reference` config's (the file
    `name`), as text ("key = value (paper.toml: value)"); a swept setting as its list of
    values; the subset of trials is not one."""
    ours, theirs = _flat(config.to_dict()), _flat(reference.to_dict())
    ours.pop("run.trials", None)
    theirs.pop("run.trials", None)
    for key, values in config.sweep:
        if not key.startswith("methods."):
            ours[key] = list(values)
    swept = dict(config.sweep)
    texts = [
        f"{key} {'swept over' if key in swept else '='} {_value_text(ours.get(key))} "
        f"({name}: {_value_text(theirs.get(key))})"
        for key in dict.fromkeys([*ours, *theirs])
        if ours.get(key) != theirs.get(key)
    ]
    for name in config.methods:
        changed = changed_method_settings(config, name)
        for key, value in changed.items():
            if f"methods.{name}.{key}" not in swept:
                default = getattr(METHODS.get(name), key)
                if isinstance(value, dict):  # a settings dataclass: the fields it sets
                    default = {field: getattr(default, field) for field in value}
                texts.append(
                    f"methods.{name}.{key} = {_value_text(value)} (the method's default: "
                    f"{_value_text(default)})"
                )
    for key, values in swept.items():
        if key.startswith("methods."):
            name, *path = key.removeprefix("methods.").split(".")
            default = METHODS.get(name)
            for field in path:  # a field, or a field of its settings dataclass
                default = getattr(default, field)
            texts.append(
                f"{key} swept over {_value_text(list(values))} (the method's default: "
                f"{_value_text(default)})"
            )
    return texts


def _flat(data: dict, prefix: str = "") -> dict:
    """`data` (a config's to_dict) as {"section.key": value}, in the config file's names."""
    flat: dict = {}
    for key, value in data.items():
        if key in ("method_settings", "sweep"):
            continue
        if key == "task_settings":  # [task]'s own settings
            flat.update({f"task.{name}": setting for name, setting in value})
            continue
        if isinstance(value, dict):
            flat.update(_flat(value, f"{prefix}{key}."))
        elif prefix:
            flat[f"{prefix}{key}"] = value
        else:  # the [run] and [demonstration] keys, else the observation model's settings
            flat[_CONFIG_KEYS.get(key, f"observation.{key}")] = value
    return flat


def _value_text(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    return str(value)


def registration_note(config: BenchConfig | None, trials: pd.DataFrame) -> str:
    """What each method's registration time holds, from the methods' declared registrations
    (the config's; without one, the general rule) and whether the observations are exact."""
    rule = "Each method's registration time is the registration it plans from plus its own transfer"
    if config is None:
        return rule + "."
    unit = "trial" if config.sweep else "state"
    first = config.trial(int(trials["trial_id"].iloc[0]))
    if own_note := config.observation.registration_note(first.methods):
        return own_note
    shared: dict = {}
    for method in first.methods:
        request = method.registration()
        shared.setdefault(request if request is not None else method.name, []).append(method)
    exact = config.observation == type(config.observation)() and not any(
        key.startswith("observation.") for key, _ in config.sweep
    )
    own = [m.name for m in first.methods if m.registration() is None]
    if exact and len(shared) == 1 and len(first.methods) > 1 and not own:
        return (
            f"The methods share one registration per {unit}, so their registration times "
            "differ only by their transfer."
        )
    parts = []
    for key, methods in shared.items():
        labels = _and([method_label(m.name) for m in methods])
        if len(methods) > 1 and key not in own:
            parts.append(f"{labels} share one registration per {unit}")
        else:
            parts.append(f"{labels} registers on its own")
    again = [
        method_label(m.name)
        for m in first.methods
        if hook(m, "registers_twice_on_noise", MethodDefaults)
    ]
    text = f"{rule}: {'; '.join(parts)}"
    if again and not exact:
        one = len(again) == 1
        text += (
            f"; {_and(again)} register{'s' if one else ''} again where noise or dropped points "
            "make the observed curve differ from the rope of known length, so "
            f"{'its time holds' if one else 'their times hold'} a second registration"
        )
    elif len(shared) < len(first.methods):
        text += ", so the times of the methods that share one differ only by their transfer"
    return text + "."


def _and(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def provenance(
    out: Path,
    info: dict,
    trials: pd.DataFrame,
    partial: bool,
    config: BenchConfig | None = None,
) -> dict:
    """Where the rows come from: the run's commit, config, dates, machine, its counts of
    states, settings, trials and rows, and the commit that wrote the report."""
    states = (
        (trials["trial_id"] % len(config.states)).nunique()
        if config is not None
        else trials.groupby(_settings_of(trials))["trial_id"].nunique().max()
    )
    settings = _settings_of(trials).nunique()
    config_data = info.get("config")
    machine = info.get("machine", {})
    return {
        "run_folder": str(out),
        "run_commit": info.get("git_commit", ""),
        "run_uncommitted_changes": info.get("git_uncommitted_changes", ""),
        "config": shipped_config_name(config_data) or info.get("config_file") or "custom",
        "config_id": info.get("config_id", ""),
        "task": (config_data or {}).get("task", ""),
        "run_started": info.get("first_started", info.get("started", "")),
        "run_finished": info.get("finished", ""),
        "machine": f"{machine.get('platform', '?')}, {machine.get('cpu_count', '?')} cores, "
        f"{info.get('workers', '?')} workers",
        "versions": ", ".join(f"{k} {v}" for k, v in info.get("versions", {}).items()),
        "states": int(states),
        # the states the config names: its [run] trials, else all its task's states
        "config_states": len(config.trials or config.states) if config else "",
        "settings": int(settings),
        "trials": int(trials["trial_id"].nunique()),
        "rows": len(trials),
        "partial": partial,
        "report_commit": git_commit(),
        "report_written": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def provenance_line(info: dict) -> str:
    partial = " PARTIAL (an unfinished run)." if info["partial"] else ""
    return (
        f"Run at commit {info['run_commit'][:10] or '?'} with config {info['config']} "
        f"(config_id {info['config_id']}), task {info['task']}, {_counts_text(info)}; started "
        f"{info['run_started']}, finished {info['run_finished'] or '-'}; {info['machine']}; "
        f"{info['versions']}. Report written {info['report_written']} at commit "
        f"{info['report_commit'][:10] or '?'}." + partial
    )


def _counts_text(info: dict) -> str:
    """'24 states, 48 rows', or '6 states under 2 settings: 12 trials, 36 rows'."""
    settings = int(info.get("settings", 1))
    if settings == 1:
        return f"{info['states']} states, {info['rows']} rows"
    return (
        f"{info['states']} states under {settings} settings: {info['trials']} trials, "
        f"{info['rows']} rows"
    )


def _settings_of(trials: pd.DataFrame) -> pd.Series:
    """Each row's swept setting ("" without a sweep)."""
    return trials["setting"].fillna("") if "setting" in trials else pd.Series("", trials.index)


def shipped_config_name(config: dict | None) -> str | None:
    """The name of the shipped config equal to `config` (run.json's), if one is."""
    if not config:
        return None
    from tsmrpm_bench import configs
    from tsmrpm_bench.config import load_config

    for path in sorted(Path(configs.__file__).parent.glob("*.toml")):
        try:
            if load_config(path).to_dict() == config:
                return path.stem
        except Exception:  # noqa: BLE001 - a shipped config that does not load matches nothing
            continue
    return None


def parameters_table(config: BenchConfig) -> pd.DataFrame:
    """One row per method: its own settings (the method object's fields), the seed, and the
    registration settings that differ from `RPMConfig()` (a swept one's first value); joinable
    with the rows on `method` (which carry the observation's settings themselves)."""
    default = RPMConfig()
    changed = {
        f.name: getattr(config.registration, f.name)
        for f in dataclasses.fields(RPMConfig)
        if getattr(config.registration, f.name) != getattr(default, f.name)
    }
    rows = []
    for name in config.methods:
        method = config.method(name) if name in METHODS.names() else None
        own = (
            {
                f.name: getattr(method, f.name)
                for f in dataclasses.fields(method)
                if f.name not in ("name", "label", "rpm")
            }
            if method is not None and dataclasses.is_dataclass(method)
            else {}
        )
        rows.append(
            {
                "method": name,
                "label": method_label(name),
                "method_settings": "; ".join(f"{k}={v}" for k, v in own.items()),
                "task": config.task,
                "seed": config.seed,
                "registration_changed": "; ".join(f"{k}={v}" for k, v in changed.items()),
            }
        )
    return pd.DataFrame(rows)
