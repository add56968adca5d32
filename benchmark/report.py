"""Reports of a run: Table I beside the paper's, figures, and report.md, with provenance.

`write_report(OUT)` reads `OUT/trials.csv` through `rows.trials_frame` (so folders of
older row formats read too), `OUT/run.json`, and `OUT/demos/` for the figures that replay a
trial through the sweep's own trial path. It writes `table1.md`, `table1.csv`,
`parameters.csv` (the methods' settings, joinable on `method`),
`figures/*.png`, `report.md` and the folder's `README.md`, all or nothing: the files are
made in a scratch folder and moved into OUT only once every one of them exists.

A run that has not finished (run.json without `finished`) is refused with the command that
resumes it; `partial=True` reports the rows it has so far (`rows.csv`), marked partial.
"""

from __future__ import annotations

import dataclasses
import shlex
import shutil
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import TypedDict

import numpy as np
import pandas as pd
from tsmrpm_bench.camera import CameraObservation
from tsmrpm_bench.config import BenchConfig, with_settings
from tsmrpm_bench.errors import UserError
from tsmrpm_bench.methods import METHODS, method_label
from tsmrpm_bench.plugins import PluginError
from tsmrpm_bench.records import Column, Demonstration, DemonstrationError, ObservationModel
from tsmrpm_bench.run_folder import FolderError, RowsError, RunFolder, git_commit
from tsmrpm_bench.sim.config import RopeConfig
from tsmrpm_bench.statistics import wilson_interval
from tsmrpm_bench.tasks import PAPER_SCORES, TASKS, Task, columns_of

from tsmrpm import RPMConfig


class PaperFigures(TypedDict):
    """A method's row of the paper's Table I: (mean, std) of the registration time (s) and of
    the distortion (m^2), and the count of overstretched trials."""

    registration_s: tuple[float, float]
    distortion: tuple[float, float]
    overstretched: int


# Table I of the paper: 7350 trials per method. Its distortion is the objective of Eq. (1)
# with the plain algorithm, so it sits beside our `paper_distortion_m2`.
PAPER_TABLE: dict[str, PaperFigures] = {
    "tps-rpm": {
        "registration_s": (0.2735, 0.0093),
        "distortion": (2.915e-5, 1.955e-5),
        "overstretched": 3968,
    },
    "tsm-rpm": {
        "registration_s": (0.2763, 0.0094),
        "distortion": (0.081e-5, 0.261e-5),
        "overstretched": 0,
    },
}
PAPER_TRIALS = 7350
TABLE_NOTE = (
    "Rates are the share of a method's trials with a 95% Wilson interval in brackets and the "
    "count in parentheses; mean ± sd is the mean and one standard deviation over the trials "
    "that ran ok; median [IQR] gives the quartiles. Distortion is the objective of Eq. (1) "
    "registering the demonstration's final shape onto the trial's (root frames, 1e-5 m^2): "
    "ours with the run's registration settings, the paper's measure with the plain algorithm "
    "(no affine regularisation, one start), the measure the paper's row uses."
)
# A sweep's distortion measures with the first listed registration settings (config.py).
SWEPT_MEASURE = (
    "ours with the run's registration settings",
    "ours with the first listed of the run's swept registration settings (one measure across "
    "the sweep)",
)
GENERIC_NOTE = (
    "Rates are the share of a method's trials with a 95% Wilson interval in brackets and the "
    "count in parentheses; mean ± sd and median [IQR] are over the trials that ran ok "
    "(registration time over all). The task's columns are described in the run folder's "
    "README.md."
)


class ReportError(UserError, ValueError):
    """A run folder that cannot be reported on."""


# What a report reads of every row: these and the task's summarised scores (the rows of every
# format hold them but the paper's distortion, which came later: optional).
REPORTED_COLUMNS = ("trial_id", "task", "method", "registration_s", "status")
OPTIONAL_COLUMNS = (
    "paper_distortion_m2",
    *(c.name for c in CameraObservation.measured if c.summary),  # a camera run's only
)


def load_trials(out: Path, partial: bool = False) -> pd.DataFrame:
    """The run's rows in the current format; with `partial`, those of rows.csv so far."""
    run = RunFolder(out)
    path = run.rows_file if partial else run.trials_file
    if not path.exists():
        raise ReportError(
            f"{path} does not exist: run `tsmrpm-bench run --out {out}` first (or point "
            "`report` at a folder that holds a run)."
        )
    try:
        trials = run.trials(partial)
    except RowsError as error:
        raise ReportError(str(error)) from None
    if trials.empty:
        raise ReportError(f"{path} holds no trials.")
    missing = [c for c in REPORTED_COLUMNS if c not in trials]
    if missing:
        raise ReportError(f"{path} lacks the columns {', '.join(missing)}: not a run's trials")
    tasks = sorted(set(trials["task"]))
    if len(tasks) > 1:
        raise ReportError(
            f"{path} holds rows of the tasks {', '.join(tasks)}; a report is of one run, of "
            "one task: report each run from its own folder"
        )
    summarised = [c.name for c in _summarised(_task(tasks[0])) if c.name not in OPTIONAL_COLUMNS]
    missing = [c for c in summarised if c not in trials]
    if missing:
        raise ReportError(f"{path} lacks the columns {', '.join(missing)}: not a run's trials")
    trials = trials.drop_duplicates(["trial_id", "method"], keep="last")
    return trials.sort_values(["trial_id", "method"], kind="stable").reset_index(drop=True)


def _groups(trials: pd.DataFrame):
    """The rows per (method, setting), in the order they first appear; the setting is the
    swept settings' values ("noise_std_m=0.002; drop_fraction=0.2"), empty without a sweep."""
    settings = trials["setting"] if "setting" in trials else pd.Series("", index=trials.index)
    return trials.assign(setting=settings).groupby(["method", "setting"], sort=False)


def _rate_cells(prefix: str, mask: pd.Series) -> dict:
    count, n = int(mask.fillna(False).sum()), len(mask)
    low, high = wilson_interval(count, n)
    return {
        prefix: count,
        f"{prefix}_rate": count / n if n else float("nan"),
        f"{prefix}_low": low,
        f"{prefix}_high": high,
    }


def _spread(prefix: str, values: pd.Series, scale: float) -> dict:
    """Mean, sd, median and quartiles of the measured values, and how many there are
    (`{prefix}_n`: a trial without the value is left out, and the table says so)."""
    values = scale * values.dropna()
    return {
        f"{prefix}_n": len(values),
        f"{prefix}_mean": values.mean(),
        f"{prefix}_std": values.std(),
        f"{prefix}_median": values.median(),
        f"{prefix}_q1": values.quantile(0.25),
        f"{prefix}_q3": values.quantile(0.75),
    }


def _task(name: str) -> Task:
    """The registered task `name`; ReportError where no built-in or loaded plug-in is it."""
    try:
        return TASKS.get(name)
    except PluginError as error:
        raise ReportError(
            f"The rows are of the task {name!r}, which is not registered: {error}"
        ) from None


def _summarised(task: Task) -> tuple[Column, ...]:
    """The columns a table summarises: the task's scores, then what an observation measures
    of itself (a camera's tracing; in the table where the rows hold it)."""
    measured = tuple(c for c in CameraObservation.measured if c.summary)
    return tuple(column for column in task.scores if column.summary) + measured


def table1(
    trials: pd.DataFrame,
    task: Task | None = None,
    with_paper: bool = True,
    grid_states: int = PAPER_TRIALS,
) -> pd.DataFrame:
    """Per method (and swept setting): n, registration time (ms), and each score the task
    summarises: a "spread" score's mean, sd, median and quartiles over the trials that ran
    ok, a "rate" score's count and rate over all trials with a 95% Wilson interval; the ok
    rate and the trials per status; then the paper's rows of the run's methods if
    `with_paper`. `task` defaults to `straighten`."""
    task = task or TASKS.get("straighten")
    statuses = sorted(set(trials["status"]) | {"ok"})
    rows = []
    for (method, setting), group in _groups(trials):
        ok = group[group["status"] == "ok"]
        states = group["trial_id"].nunique()
        row = {
            "method": method,
            "label": method_label(method),
            "setting": setting,
            "source": "this run",
            "n": len(group),
            "states_of_grid": f"{states} of {grid_states}",
            **_spread("registration_ms", group["registration_s"], 1e3),
        }
        for column in _summarised(task):
            if column.name not in group:
                continue
            if column.summary == "spread":
                row.update(_spread(column.name, ok[column.name], 1.0))
            else:
                row.update(_rate_cells(column.name, group[column.name]))
        row.update(_rate_cells("ok", group["status"] == "ok"))
        row.update({f"status_{s}": int((group["status"] == s).sum()) for s in statuses})
        rows.append(row)
    ran = set(trials["method"])
    for method, paper in PAPER_TABLE.items() if with_paper else ():
        if method not in ran:
            continue
        low, high = wilson_interval(paper["overstretched"], PAPER_TRIALS)
        rows.append(
            {
                "method": method,
                "label": method_label(method),
                "source": "paper",
                "n": PAPER_TRIALS,
                "states_of_grid": f"{PAPER_TRIALS} of {PAPER_TRIALS}",
                "registration_ms_mean": round(1e3 * paper["registration_s"][0], 9),
                "registration_ms_std": round(1e3 * paper["registration_s"][1], 9),
                "paper_distortion_m2_mean": paper["distortion"][0],
                "paper_distortion_m2_std": paper["distortion"][1],
                "overstretched": paper["overstretched"],
                "overstretched_rate": paper["overstretched"] / PAPER_TRIALS,
                "overstretched_low": low,
                "overstretched_high": high,
            }
        )
    table = pd.DataFrame(rows)
    rates = [c.name for c in _summarised(task) if c.summary == "rate"]
    counts = ["n", *rates, "ok", *[c for c in table if c.startswith("status_")]]
    for name in counts:
        if name in table:
            table[name] = table[name].astype("Int64")
    return table


def rate_text(row: pd.Series, prefix: str) -> str:
    """'54.8% [53.6, 55.9] (4025/7350)'; empty where the row has no such count."""
    if prefix not in row or pd.isna(row[prefix]):
        return ""
    return (
        f"{100 * row[f'{prefix}_rate']:.1f}% [{100 * row[f'{prefix}_low']:.1f}, "
        f"{100 * row[f'{prefix}_high']:.1f}] ({int(row[prefix])}/{int(row['n'])})"
    )


def _mean_sd(row: pd.Series, prefix: str, scale: float, digits: int, of: int | None) -> str:
    """'0.513 ± 0.269', with '(n=K)' where the K values are fewer than the `of` trials they
    should cover; empty where there is no value."""
    mean, std = row.get(f"{prefix}_mean"), row.get(f"{prefix}_std")
    if mean is None or pd.isna(mean):
        return ""
    text = f"{scale * mean:.{digits}f}"
    if not pd.isna(std):
        text += f" ± {scale * std:.{digits}f}"
    count = row.get(f"{prefix}_n")
    if count is not None and not pd.isna(count) and (of is None or int(count) != of):
        text += f" (n={int(count)})"
    return text


def _median_iqr(row: pd.Series, prefix: str, scale: float, digits: int) -> str:
    median = row.get(f"{prefix}_median")
    if median is None or pd.isna(median):
        return ""
    q1, q3 = scale * row[f"{prefix}_q1"], scale * row[f"{prefix}_q3"]
    return f"{scale * median:.{digits}f} [{q1:.{digits}f}, {q3:.{digits}f}]"


def table1_markdown(
    table: pd.DataFrame,
    task: Task | None = None,
    provenance: dict | None = None,
    conditions: Conditions | None = None,
) -> str:
    """The table as Markdown, its notes under it (what its figures are, how the run differs
    from the paper's `conditions`), and the run's provenance if given."""
    task = task or TASKS.get("straighten")
    scores = [c for c in _summarised(task) if f"{c.name}_mean" in table or c.name in table]
    status_columns = [c for c in table if c.startswith("status_") and c != "status_ok"]
    header = ["method", "source", "states", "registration time (ms), mean ± sd", "median [IQR]"]
    for column in scores:
        unit = f" ({column.unit})" if column.unit else ""
        if column.summary == "spread":
            header += [f"{column.heading}{unit}, mean ± sd", "median [IQR]"]
        else:
            header.append(column.heading)
    header += ["ok", *(c.removeprefix("status_") for c in status_columns)]
    swept = "setting" in table and (table["setting"].fillna("") != "").any()
    if swept:
        header.insert(1, "setting")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in table.iterrows():
        ours = row["source"] == "this run"
        trials = int(row["n"]) if ours else None
        ok = int(row["ok"]) if ours else None
        cells = [
            row["label"],
            row["source"],
            row["states_of_grid"],
            _mean_sd(row, "registration_ms", 1.0, 1, trials),
            _median_iqr(row, "registration_ms", 1.0, 1),
        ]
        for column in scores:
            if column.summary == "spread":
                cells += [
                    _mean_sd(row, column.name, column.scale, column.digits, ok),
                    _median_iqr(row, column.name, column.scale, column.digits),
                ]
            else:
                cells.append(rate_text(row, column.name))
        cells += [rate_text(row, "ok"), *(_integer(row[c]) for c in status_columns)]
        if swept:
            cells.insert(1, "" if pd.isna(row.get("setting")) else row["setting"])
        lines.append("| " + " | ".join(cells) + " |")
    notes = _table_notes(table, task, conditions or Conditions(), provenance)
    if provenance:
        notes.append(provenance_line(provenance))
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


# --- the run's conditions against the paper's ---------------------------------------------

PAPER_METHODS = tuple(PAPER_TABLE)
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
    """How a run ran, against configs/paper.toml.

    Attributes
    ----------
    differences : tuple of str
        Every setting of the run's config that differs from the paper config's, as
        "observation.noise_std_m = 0.003 (paper.toml: 0.0)"; the subset of states is not one
        (the table's states column and its note give it).
    paper_left_out : str
        Why the paper's published rows are not shown ("" where the run's conditions are the
        paper's and they are).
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
    paper_left_out: str = ""
    registration_note: str = ""
    swept_registration: bool = False
    shared_registration: bool = False


def paper_config() -> BenchConfig:
    """configs/paper.toml, the config of the paper's Table I."""
    from tsmrpm_bench import configs
    from tsmrpm_bench.config import load_config

    return load_config(Path(configs.__file__).parent / "paper.toml")


def run_conditions(config: BenchConfig | None, trials: pd.DataFrame) -> Conditions:
    """The run's `config` (run.json's; None where the folder has none) against the paper's,
    with the rows it wrote."""
    task = str(trials["task"].iloc[0])
    if config is None:
        reason = (
            "the folder has no run.json to say how the run ran"
            if task == "straighten"
            else f"the paper's Table I is of the straighten task, not {task}"
        )
        return Conditions(
            differences=("unknown: the folder has no readable run.json",),
            paper_left_out=f"The paper's rows are left out: {reason}.",
            registration_note=_registration_note(None, trials),
        )
    paper = paper_config()
    reasons = _paper_differences(config, paper)
    if not set(PAPER_METHODS) & set(trials["method"]):
        reasons.append(f"it runs neither {' nor '.join(map(method_label, PAPER_METHODS))}")
    note = _registration_note(config, trials)
    differences = config_differences(config, paper)
    if reasons and config.trials is not None:  # else the table's subset note says it
        differences.insert(
            0, f"run.trials = {len(config.trials)} of the {len(config.states)} states"
        )
    return Conditions(
        differences=tuple(differences),
        paper_left_out=f"The paper's rows are left out: {'; '.join(reasons)}." if reasons else "",
        registration_note=note,
        shared_registration=note.startswith("The methods share one registration"),
        swept_registration=any(key.startswith("registration.") for key, _ in config.sweep),
    )


def _paper_differences(config: BenchConfig, paper: BenchConfig) -> list[str]:
    """Why the run's conditions are not those of the paper's Table I (none where they are)."""
    if config.task != paper.task:
        return [f"the paper's Table I is of the {paper.task} task, not {config.task}"]
    reasons = []
    swept = {key.split(".", 1)[0] for key, _ in config.sweep}
    if config.observation != paper.observation or "observation" in swept:
        reasons.append("its observations are not the paper's exact rope nodes")
    if not _states_within(config.grid, paper.grid):
        reasons.append("its grid has states outside the paper's")
    if config.registration != paper.registration or "registration" in swept:
        reasons.append("its registration settings are not the paper's")
    changed = [
        name
        for name in PAPER_METHODS
        if name in config.methods
        and (
            _changed_method_settings(config, name)
            or any(key.startswith(f"methods.{name}.") for key, _ in config.sweep)
        )
    ]
    if changed:
        reasons.append(
            f"its {' and '.join(map(method_label, changed))} settings are not the paper's"
        )
    if config.simulation != paper.simulation:
        reasons.append("its simulation settings are not the paper's")
    if config.demo_frames != paper.demo_frames:
        reasons.append(
            f"its demonstration has {config.demo_frames} frames, not {paper.demo_frames}"
        )
    return reasons


def _states_within(grid, paper_grid) -> bool:
    """Whether every state of `grid` is a state of `paper_grid` (each axis a subset)."""
    return all(
        all(np.isclose(value, getattr(paper_grid, axis.name)).any() for value in values)
        for axis in dataclasses.fields(grid)
        for values in [getattr(grid, axis.name)]
    )


def _changed_method_settings(config: BenchConfig, name: str) -> dict:
    """The [methods.NAME] settings of `config` that differ from the method's defaults."""
    method = METHODS.get(name)
    return {
        key: value
        for key, value in dict(config.method_settings).get(name, ())
        if with_settings(method, {key: value}) != method
    }


def config_differences(config: BenchConfig, paper: BenchConfig) -> list[str]:
    """Every setting of `config` that differs from `paper`'s, as text ("key = value
    (paper.toml: value)"); a swept setting as its list of values; the subset of trials
    is not one."""
    ours, theirs = _flat(config.to_dict()), _flat(paper.to_dict())
    ours.pop("run.trials", None)
    theirs.pop("run.trials", None)
    for key, values in config.sweep:
        if not key.startswith("methods."):
            ours[key] = list(values)
    swept = dict(config.sweep)
    texts = [
        f"{key} {'swept over' if key in swept else '='} {_value_text(ours.get(key))} "
        f"(paper.toml: {_value_text(theirs.get(key))})"
        for key in dict.fromkeys([*ours, *theirs])
        if ours.get(key) != theirs.get(key)
    ]
    for name in config.methods:
        changed = _changed_method_settings(config, name)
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


def _registration_note(config: BenchConfig | None, trials: pd.DataFrame) -> str:
    """What each method's registration time holds, from the methods' declared registrations
    (the config's; without one, the general rule) and whether the observations are exact."""
    rule = "Each method's registration time is the registration it plans from plus its own transfer"
    if config is None:
        return rule + "."
    unit = "trial" if config.sweep else "state"
    first = config.trial(int(trials["trial_id"].iloc[0]))
    if isinstance(config.observation, CameraObservation):
        return _camera_registration_note(rule, first)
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
        if getattr(m, "known_length", False) and m.registration() is not None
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


def _camera_registration_note(rule: str, first) -> str:
    """The registration note of a camera run: on a cloud the methods that plan from the traced
    rope register onto it, the others onto the cloud; on the nodes, as for any nodes."""
    traced = [m for m in first.methods if hasattr(m, "registration_for")]
    cloud = [m for m in first.methods if not hasattr(m, "registration_for")]
    parts = []
    if cloud:
        parts.append(f"{_and([method_label(m.name) for m in cloud])} onto the cloud")
    if traced:
        parts.append(f"{_and([method_label(m.name) for m in traced])} onto the rope traced in it")
    return (
        f"{rule}. On a camera's cloud the training rope is registered {' and '.join(parts)}, "
        "each method its own registration (the tracing is the observation's, not counted); "
        "on the nodes (camera = nodes) the methods of one kind of registration share it, as "
        "in the paper's run."
    )


def _and(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _table_notes(
    table: pd.DataFrame, task: Task, conditions: Conditions, provenance: dict | None
) -> list[str]:
    """The table's notes, each true of the run: what its figures are, what a registration
    time holds, how the run differs from configs/paper.toml, and why the paper's rows are
    left out or what part of the paper's states the run covers."""
    if task.scores == PAPER_SCORES:
        note = TABLE_NOTE.replace(*SWEPT_MEASURE) if conditions.swept_registration else TABLE_NOTE
    else:
        note = GENERIC_NOTE
    notes = [f"{note} {conditions.registration_note}".rstrip()]
    if conditions.differences:
        notes.append(
            "This run differs from configs/paper.toml in: "
            + "; ".join(conditions.differences)
            + "."
        )
    if conditions.paper_left_out:
        notes.append(conditions.paper_left_out)
    ours = table[table["source"] == "this run"]
    states = int(provenance["states"]) if provenance else None
    named = provenance.get("config_states") if provenance else None
    if states is not None and named and states < int(named):
        notes.append(
            f"This run covers {states} of the {named} states its config names (a run of "
            "some trials, `--trials` or `--limit`, or an unfinished one)."
        )
    if len(ours) and (table["source"] == "paper").any() and states != PAPER_TRIALS:
        covered = f"{states} of {PAPER_TRIALS} states" if states else "part"
        settings = int(provenance["settings"]) if provenance else 1
        trials = (
            f", {provenance['trials']} trials: each state under {settings} settings"
            if provenance and settings > 1
            else ""
        )
        notes.append(
            f"This run is a subset ({covered} of the paper's grid{trials}); the paper's rows "
            f"are over all {PAPER_TRIALS}."
        )
    return notes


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


def summary_lines(trials: pd.DataFrame, task: Task | None = None) -> list[str]:
    """One line per method (and setting): its rates, ok count and medians."""
    task = task or TASKS.get("straighten")
    lines = []
    for (method, setting), group in _groups(trials):
        ok = group[group["status"] == "ok"]
        failed = {s: int(n) for s, n in group["status"].value_counts().items() if s != "ok"}
        failures = ", ".join(f"{n} {s}" for s, n in failed.items()) or "none failed"
        parts = [
            f"{int(group[c.name].fillna(False).astype(bool).sum())} of {len(group)} trials "
            f"{c.heading}"
            for c in _summarised(task)
            if c.summary == "rate" and c.name in group
        ]
        medians = [
            _median_text(c.heading, ok[c.name], c.scale, ".3g", f" {c.unit}".rstrip(), len(ok))
            for c in _summarised(task)
            if c.summary == "spread" and c.name in group
        ]
        medians.append(
            _median_text("registration", group["registration_s"], 1e3, ".0f", " ms", len(group))
        )
        lines.append(
            f"{method_label(method)} ({method}{', ' + setting if setting else ''}): "
            + ", ".join(parts + [f"{len(ok)} ran ok ({failures})"])
            + "; "
            + ", ".join(medians)
            + "."
        )
    return lines


def _median_text(name: str, values: pd.Series, scale: float, spec: str, unit: str, of: int) -> str:
    measured = values.dropna()
    if measured.empty:
        return f"no {name} measured"
    counted = "" if len(measured) == of else f" (of {len(measured)} measured)"
    return f"median {name} {scale * measured.median():{spec}}{unit}{counted}"


def unfinished_message(out: Path, info: dict) -> str:
    """What an unfinished run lacks, and the command that resumes it."""
    done = 0
    if RunFolder(out).has_rows():
        try:
            rows = RunFolder(out).trials(partial=True)
            methods = set(info.get("config", {}).get("methods", ()))
            per_state = rows.groupby("trial_id")["method"].agg(set)
            done = int(sum(methods <= found for found in per_state))
        except RowsError:
            done = 0
    command = _resume(info["command"], out) if info.get("command") else resume_command(out, info)
    return (
        f"{out} holds an unfinished run ({done} of {info.get('trials_requested', '?')} states "
        f"done; run.json has no `finished`). Resume it with\n  {command}\nor report the "
        f"rows it has so far, marked partial, with `tsmrpm-bench report --partial {out}`."
    )


def _resume(command: list[str], out: Path) -> str:
    """The run's own command line (run.json's) with --resume, writing into `out` (where the
    folder is now, should it have been moved)."""
    words: list[str] = []
    for word in command:
        if words and words[-1] == "--out":
            word = str(out)
        elif word.startswith("--out="):
            word = f"--out={out}"
        words.append(word)
    words += [] if "--resume" in words else ["--resume"]
    return " ".join(shlex.quote(word) for word in words)


def resume_command(out: Path, info: dict) -> str:
    config = info.get("config") or {}
    name = shipped_config_name(config) or "CONFIG.toml"
    command = f"tsmrpm-bench run --config {name} --out {out} --resume"
    everything = len(config.get("trials") or ()) or _grid_size(config)
    if info.get("trials_requested") not in (None, everything):
        command += " --trials ... (the same --trials or --limit as the first run)"
    if info.get("workers"):
        command += f" --workers {info['workers']}"
    return command


def write_report(out: Path, partial: bool = False) -> list[Path]:
    """Write every report file into `out`, all or none; returns the paths written."""
    out = Path(out)
    try:
        info = RunFolder(out).info()
    except FolderError as error:
        raise ReportError(str(error)) from None
    if info and "finished" not in info and not partial:
        raise ReportError(unfinished_message(out, info))
    partial = partial and bool(info) and "finished" not in info
    config, demo = _run_config(out, info)  # first: the run's plug-ins name its rows' task
    trials = load_trials(out, partial=partial)
    if config is not None and set(trials["task"]) != {config.task}:
        raise ReportError(
            f"{out}: run.json is of the task {config.task}, its rows of "
            f"{', '.join(sorted(set(trials['task'])))}: the folder mixes two runs"
        )
    scratch = Path(tempfile.mkdtemp(prefix=".report-", dir=out))
    try:
        names = _write_all(out, scratch, trials, info, config, demo, partial)
        written = _move_into(scratch, out, names)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return written


def _write_all(out, scratch, trials, info, config, demo, partial) -> list[str]:
    from tsmrpm_bench import figures as plots

    replays = _replay_figures()

    task = _task(str(trials["task"].iloc[0]))
    rope_length_m = (config.simulation.rope if config else RopeConfig()).length_m
    conditions = run_conditions(config, trials)
    with_paper = not conditions.paper_left_out
    grid_states = len(config.states) if config else PAPER_TRIALS
    table = table1(trials, task, with_paper, grid_states)
    source = provenance(out, info, trials, partial, config)
    for key, value in source.items():
        table[key] = value
    table.to_csv(scratch / "table1.csv", index=False)
    markdown = table1_markdown(table, task, source, conditions)
    (scratch / "table1.md").write_text(markdown)
    names = ["table1.csv", "table1.md"]
    if config is not None:
        parameters_table(config).to_csv(scratch / "parameters.csv", index=False)
        names.append("parameters.csv")
    figures = scratch / "figures"
    figures.mkdir()
    drawn, notes = [], []
    if task.scores != PAPER_SCORES:
        rates = [column.name for column in task.scores if column.summary == "rate"]
        shown = plots.task_trial(trials, rates[0]) if rates else None
        if not rates:
            notes.append(f"The task {task.name} has no rate to show a trial by.")
        elif blocked := _unreplayable(config, demo, shown, trials, replays, ("steps.png",)):
            notes.append(blocked)
        else:
            assert shown is not None and replays is not None  # else _unreplayable says why
            methods = list(dict.fromkeys(trials["method"]))
            drawn.append(
                replays.steps_figure(
                    shown.trial_id, methods, config, demo, figures / "steps.png", shown.why
                )
            )
    else:
        drawn = plots.row_figures(trials, rope_length_m, figures, conditions.shared_registration)
        showcase = plots.showcase(trials)
        files = SHOWCASE_FILES + (CAMERA_FILES if "camera" in trials else ())
        if blocked := _unreplayable(config, demo, showcase, trials, replays, files):
            notes.append(blocked)
        else:
            assert showcase is not None and replays is not None  # else _unreplayable says why
            methods = list(dict.fromkeys(trials["method"]))
            drawn += replays.trial_figures(
                showcase.trial_id, methods, config, demo, figures, showcase.why
            )
            if isinstance(config.observation, CameraObservation):
                drawn += replays.camera_trial(trials, config, demo, figures)
    report = ["# Benchmark report" + (" (partial)" if partial else ""), ""]
    report += [f"- {line}" for line in summary_lines(trials, task)] + [""]
    report += ["## Table I", "", markdown]
    report += [f"_{note}_\n" for note in notes]
    report += ["## Figures", ""]
    for path, caption in drawn:
        report += [f"![{path.stem}](figures/{path.name})", "", caption, ""]
    report += ["## Provenance", ""]
    report += [f"- {key}: {value}" for key, value in source.items()] + [""]
    (scratch / "report.md").write_text("\n".join(report))
    model = type(config.observation) if config is not None else None
    (scratch / "README.md").write_text(folder_readme(task, model))
    return [*names, "figures", "report.md", "README.md"]


# The files of the figures that replay a trial (`replay_figures`), named where they are left out.
SHOWCASE_FILES = ("trial.png", "tangent_graphs.png", "final_shapes.png")
CAMERA_FILES = ("camera_trial.png",)


def _replay_figures():
    """The module of the figures that replay a trial; None where the simulator (PyBullet) is
    not installed, so that the report still writes its tables and the rows' figures."""
    try:
        from tsmrpm_bench import replay_figures
    except ImportError as error:
        if (getattr(error, "name", None) or "").split(".")[0] != "pybullet":
            raise
        return None
    return replay_figures


def _unreplayable(config, demo, shown, trials: pd.DataFrame, replays, files) -> str:
    """Why no trial can be replayed for the report's figures `files` (the note it writes
    instead), or "" where `shown` can be, with the run's config and demonstration."""
    if replays is None:
        return (
            f"The figures that replay a trial ({', '.join(files)}) are left out: they need "
            "PyBullet, which is not installed here (`pip install 'tsmrpm[bench]'`)."
        )
    if config is None or demo is None:
        return "The trial figures need the run's run.json and demos/; this folder lacks them."
    if shown is None:
        return "No trial ran ok with every method, so no trial is shown."
    if unknown := sorted(set(trials["method"]) - set(METHODS.names())):
        return f"No trial is replayed: methods {', '.join(unknown)} are not registered."
    return ""


def _move_into(scratch: Path, out: Path, names: list[str]) -> list[Path]:
    written = []
    for name in names:
        target = RunFolder(out).output(name)
        if target.is_dir():
            shutil.rmtree(target)
        (scratch / name).replace(target)
        written += sorted(target.iterdir()) if target.is_dir() else [target]
    return written


def folder_readme(task: Task | None = None, model: type[ObservationModel] | None = None) -> str:
    """The README of a run folder: its files and the columns of its rows (`task`'s, observed
    by `model`)."""
    task = task or TASKS.get("straighten")
    columns = "\n".join(f"- `{c.name}`: {c.doc}" for c in columns_of(task, model))
    return FOLDER_README.format(columns=columns)


FOLDER_README = """# A run of tsmrpm-bench

A *state* is one of the task's test states (for the paper's tasks a grid point (P0, theta0,
L0, theta_c)); a *trial* is a state under one combination of the swept settings, named by
`trial_id`; each method's run of it is one row of `trials.csv`.

- `run.json`: the config, package versions, git commit, machine, start and end, totals.
- `rows.csv`: rows appended as states finish (a resumed run continues it).
- `trials.csv`: every row, sorted by (trial_id, method); one per trial.
- `demos/`: the recorded demonstration of the task.
- `parameters.csv`: per method its settings, the seed and the registration settings that
  differ from the default; join on `method` (the rows carry the observation's settings).
- `table1.md`, `table1.csv`, `report.md`, `figures/`: written by `tsmrpm-bench report`.

Columns of `trials.csv` (SI units; an empty cell is a value not measured):

{columns}

Folders written before the booleans and units were spelled out read the same
(`tsmrpm_bench.run_folder.read_rows`): there `overstretched` and `severed` are 0/1,
`severed_frame` is -1 when the rope did not sever, `distortion` is `distortion_m2`, and
`paper_distortion_m2` is absent.
"""


def _run_config(out: Path, info: dict) -> tuple[BenchConfig | None, Demonstration | None]:
    if not info:
        return None, None
    run = RunFolder(out)
    try:
        config = run.config()
    except PluginError as error:
        raise ReportError(f"{run.run_file}: the run's plug-ins cannot be loaded: {error}") from None
    except FolderError:  # a config of an older version of the harness
        return None, None
    demo_path = run.demonstration_file(config.task)
    if not demo_path.exists():
        return config, None
    try:
        return config, Demonstration.load(demo_path)[0]
    except DemonstrationError as error:
        raise ReportError(str(error)) from None


def _grid_size(config: dict) -> int:
    grid = config.get("grid") or {}
    return int(np.prod([len(v) for v in grid.values()])) if grid else 0


def _integer(value) -> str:
    return "" if pd.isna(value) else str(int(value))
