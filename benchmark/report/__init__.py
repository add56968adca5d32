"""Reports of a run: the tables, the figures, and report.md, with provenance.

`write_report(OUT)` reads `OUT/trials.csv` through `RunFolder.trials` (so folders of older
row formats read too), `OUT/run.json`, and `OUT/demos/` for the figures that replay a trial
through the sweep's own trial path. It writes `table1.md`, `table1.csv`, `parameters.csv`
(the methods' settings, joinable on `method`), `figures/*.png`, `report.md` and the folder's
`README.md`, all or nothing: the files are made in a scratch folder and moved into OUT only
once every one of them exists.

The report is in parts, and names no task, method or observation model: the tables from the
columns the task and the observation declare (`tables`); the conditions against the task's
reference, and the provenance (`conditions`); the figures each plug-in adds
(`Task.report_figures`, the observation model's `report_figures`), drawn from the rows alone
(`plots`) or replayed in the simulator where a plug-in asks (`replays`, which needs
PyBullet, left out and said so where it is absent).

A run that has not finished (run.json without `finished`) is refused with the command that
resumes it; `partial=True` reports the rows it has so far (`rows.csv`), marked partial.
"""

from __future__ import annotations

import shlex
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.errors import UserError
from tsmrpm_bench.plugins import PluginError, hook
from tsmrpm_bench.records import (
    Demonstration,
    DemonstrationError,
    ObservationModel,
)
from tsmrpm_bench.report.conditions import (
    Conditions,
    config_differences,
    parameters_table,
    provenance,
    provenance_line,
    run_conditions,
    shipped_config_name,
)
from tsmrpm_bench.report.figures import Figures
from tsmrpm_bench.report.tables import summarised, summary_lines, table1, table1_markdown
from tsmrpm_bench.run_folder import FolderError, RowsError, RunFolder
from tsmrpm_bench.tasks import TASKS, RopeTask, Task, columns_of

__all__ = [
    "Conditions",
    "ReportError",
    "config_differences",
    "load_trials",
    "parameters_table",
    "provenance",
    "provenance_line",
    "run_conditions",
    "shipped_config_name",
    "summary_lines",
    "table1",
    "table1_markdown",
    "write_report",
]


class ReportError(UserError, ValueError):
    """A run folder that cannot be reported on."""


# What a report reads of every row: these and the task's summarised scores.
REPORTED_COLUMNS = ("trial_id", "task", "method", "registration_s", "status")


def load_trials(
    out: Path, partial: bool = False, model: type[ObservationModel] | None = None
) -> pd.DataFrame:
    """The run's rows in the current format; with `partial`, those of rows.csv so far. They
    must hold the columns the task summarises (those of the observation `model` and the
    task's `optional` scores, which older row formats lack, aside)."""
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
    required = [c.name for c in summarised(_task(tasks[0])) if not c.optional]
    missing = [c for c in required if c not in trials]
    if missing:
        raise ReportError(f"{path} lacks the columns {', '.join(missing)}: not a run's trials")
    trials = trials.drop_duplicates(["trial_id", "method"], keep="last")
    return trials.sort_values(["trial_id", "method"], kind="stable").reset_index(drop=True)


def _task(name: str) -> Task:
    """The registered task `name`; ReportError where no built-in or loaded plug-in is it."""
    try:
        return TASKS.get(name)
    except PluginError as error:
        raise ReportError(
            f"The rows are of the task {name!r}, which is not registered: {error}"
        ) from None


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
    task = config.task_object if config is not None else _task(str(trials["task"].iloc[0]))
    model = type(config.observation) if config is not None else None
    reference = hook(task, "reference", RopeTask)
    conditions = run_conditions(config, trials, task)
    with_reference = reference is not None and not conditions.reference_left_out
    rows = reference.rows(set(trials["method"])) if with_reference else ()
    grid_states = len(config.states) if config else (reference.states if reference else None)
    table = table1(trials, task, model, rows, grid_states)
    source = provenance(out, info, trials, partial, config)
    for key, value in source.items():
        table[key] = value
    table.to_csv(scratch / "table1.csv", index=False)
    markdown = table1_markdown(table, task, model, source, conditions)
    (scratch / "table1.md").write_text(markdown)
    names = ["table1.csv", "table1.md"]
    if config is not None:
        parameters_table(config).to_csv(scratch / "parameters.csv", index=False)
        names.append("parameters.csv")
    figures = scratch / "figures"
    figures.mkdir()
    made = hook(task, "report_figures", RopeTask)(trials, config, demo, figures, conditions)
    if config is not None:
        made += config.observation.report_figures(trials, config, demo, figures) or Figures()
    drawn, notes = list(made.drawn), list(made.notes)
    report = ["# Benchmark report" + (" (partial)" if partial else ""), ""]
    report += [f"- {line}" for line in summary_lines(trials, task, model)] + [""]
    report += ["## Table I", "", markdown]
    report += [f"_{note}_\n" for note in notes]
    report += ["## Figures", ""]
    for path, caption in drawn:
        report += [f"![{path.stem}](figures/{path.name})", "", caption, ""]
    report += ["## Provenance", ""]
    report += [f"- {key}: {value}" for key, value in source.items()] + [""]
    (scratch / "report.md").write_text("\n".join(report))
    (scratch / "README.md").write_text(folder_readme(task, model))
    return [*names, "figures", "report.md", "README.md"]


def _move_into(scratch: Path, out: Path, names: list[str]) -> list[Path]:
    written = []
    for name in names:
        target = RunFolder(out).output(name)
        if target.is_dir():
            shutil.rmtree(target)
        (scratch / name).replace(target)
        written += sorted(target.iterdir()) if target.is_dir() else [target]
    return written


def folder_readme(task: Task, model: type[ObservationModel] | None = None) -> str:
    """The README of a run folder: its files and the columns of its rows (`task`'s, observed
    by `model`)."""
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
