"""Reports of a run: Table I beside the paper's, figures, and report.md, with provenance.

`write_report(OUT)` reads `OUT/trials.csv` through :func:`rows.trials_frame` (so folders of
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
import hashlib
import json
import shlex
import shutil
import subprocess
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import Demonstration, DemonstrationError
from tsmrpm_bench.folder import FolderError, read_json
from tsmrpm_bench.methods import METHODS
from tsmrpm_bench.plugins import PluginError, load_plugins
from tsmrpm_bench.rows import RowsError, trials_frame
from tsmrpm_bench.sim.config import RopeConfig
from tsmrpm_bench.trial import COLUMNS

from tsmrpm import RPMConfig

# Table I of the paper: 7350 trials per method. Its distortion is the objective of Eq. (1)
# with the plain algorithm, so it sits beside our `paper_distortion_m2`.
PAPER_TABLE = {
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
# How the paper writes the methods' names; other methods keep their own.
METHOD_LABELS = {
    "tps-rpm": "TPS-RPM",
    "tsm-rpm": "TSM-RPM",
    "tsm-rpm-paper": "TSM-RPM (observed length)",
    "tps-rpm-anchored": "TPS-RPM (root anchored)",
    "tsm-rpm-anchored": "TSM-RPM (root anchored)",
    "tsm-rpm-tangent": "TSM-RPM (Eq. 10)",
    "cpd": "CPD",
    "tsm-cpd": "TSM-CPD",
}
Z95 = 1.959963984540054
TABLE_NOTE = (
    "Rates are the share of a method's trials with a 95% Wilson interval in brackets and the "
    "count in parentheses; mean ± sd is the mean and one standard deviation over the trials "
    "that ran ok; median [IQR] gives the quartiles. Distortion is the objective of Eq. (1) "
    "registering the demonstration's final shape onto the trial's (root frames, 1e-5 m^2): "
    "ours with the run's registration settings, the paper's measure with the plain algorithm "
    "(no affine regularisation, one start), the measure the paper's row uses. The methods "
    "share one registration per state, so their registration times differ only by their "
    "transfer."
)


class ReportError(ValueError):
    """A run folder that cannot be reported on."""


# What a report reads of every row (the rows of every format hold them; the paper's
# distortion, the config's fingerprint and the settings' columns came later: optional).
OPTIONAL_COLUMNS = ("paper_distortion_m2", "config_id", "noise_std_m", "drop_fraction", "setting")
REPORTED_COLUMNS = tuple(c for c in COLUMNS if c not in OPTIONAL_COLUMNS)


def method_label(method: str) -> str:
    """A method's name as the paper writes it (its own name if the paper has none)."""
    return METHOD_LABELS.get(method, method)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval of a proportion (95% by default); (nan, nan) for n = 0."""
    if n == 0:
        return float("nan"), float("nan")
    rate = successes / n
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exactly 0 and 1 at the ends
    high = 1.0 if successes == n else min(1.0, centre + half)
    return float(low), float(high)


def load_trials(out: Path, partial: bool = False) -> pd.DataFrame:
    """The run's rows in the current format; with `partial`, those of rows.csv so far."""
    out = Path(out)
    path = out / ("rows.csv" if partial else "trials.csv")
    if not path.exists():
        raise ReportError(
            f"{path} does not exist: run `tsmrpm-bench run --out {out}` first (or point "
            "`report` at a folder that holds a run)."
        )
    try:
        trials = trials_frame(path, torn_tail=partial)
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


def table1(
    trials: pd.DataFrame, with_paper: bool = True, grid_states: int = PAPER_TRIALS
) -> pd.DataFrame:
    """Per method: n, registration time (ms) and both distortions (m^2) as mean, sd, median
    and quartiles, overstretched, severed and ok as counts and rates with 95% Wilson
    intervals, trials per status; then the paper's rows if `with_paper`."""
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
            **_spread("distortion_m2", ok["distortion_m2"], 1.0),
        }
        if "paper_distortion_m2" in ok:
            row.update(_spread("paper_distortion_m2", ok["paper_distortion_m2"], 1.0))
        row.update(_rate_cells("overstretched", group["overstretched"]))
        row.update(_rate_cells("severed", group["severed"]))
        row.update(_rate_cells("ok", group["status"] == "ok"))
        row.update({f"status_{s}": int((group["status"] == s).sum()) for s in statuses})
        rows.append(row)
    for method, paper in PAPER_TABLE.items() if with_paper else ():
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
    counts = ["n", "overstretched", "severed", "ok", *[c for c in table if c.startswith("status_")]]
    for column in counts:
        if column in table:
            table[column] = table[column].astype("Int64")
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


def table1_markdown(table: pd.DataFrame, provenance: dict | None = None) -> str:
    """Table I as Markdown, its note under it, and the run's provenance if given."""
    status_columns = [c for c in table if c.startswith("status_") and c != "status_ok"]
    header = [
        "method",
        "source",
        "states",
        "registration time (ms), mean ± sd",
        "median [IQR]",
        "distortion (1e-5 m²), mean ± sd",
        "median [IQR]",
        "paper's measure (1e-5 m²), mean ± sd",
        "overstretched",
        "severed",
        "ok",
    ] + [c.removeprefix("status_") for c in status_columns]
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
            _mean_sd(row, "distortion_m2", 1e5, 3, ok),
            _median_iqr(row, "distortion_m2", 1e5, 3),
            _mean_sd(row, "paper_distortion_m2", 1e5, 3, ok),
            rate_text(row, "overstretched"),
            rate_text(row, "severed"),
            rate_text(row, "ok"),
            *(_integer(row[c]) for c in status_columns),
        ]
        if swept:
            cells.insert(1, "" if pd.isna(row.get("setting")) else row["setting"])
        lines.append("| " + " | ".join(cells) + " |")
    notes = [TABLE_NOTE]
    ours = table[table["source"] == "this run"]
    if len(ours) and not ours["states_of_grid"].str.startswith(f"{PAPER_TRIALS} of").all():
        notes.append(
            f"This run is a subset ({ours['states_of_grid'].iloc[0]} states of the grid); the "
            f"paper's rows are over all {PAPER_TRIALS}."
        )
    if provenance:
        notes.append(provenance_line(provenance))
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


def provenance(out: Path, info: dict, trials: pd.DataFrame, partial: bool) -> dict:
    """Where the rows come from: the run's commit, config, dates, machine and n, and the
    commit that wrote the report."""
    config = info.get("config")
    digest = (
        hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:12]
        if config
        else ""
    )
    machine = info.get("machine", {})
    return {
        "run_folder": str(out),
        "run_commit": info.get("git_commit", ""),
        "run_uncommitted_changes": info.get("git_uncommitted_changes", ""),
        "config": shipped_config_name(config) or "custom",
        "config_sha256": digest,
        "task": (config or {}).get("task", ""),
        "run_started": info.get("first_started", info.get("started", "")),
        "run_finished": info.get("finished", ""),
        "machine": f"{machine.get('platform', '?')}, {machine.get('cpu_count', '?')} cores, "
        f"{info.get('workers', '?')} workers",
        "versions": ", ".join(f"{k} {v}" for k, v in info.get("versions", {}).items()),
        "states": int(trials["trial_id"].nunique()),
        "trials": len(trials),
        "partial": partial,
        "report_commit": _git_commit(),
        "report_written": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def provenance_line(info: dict) -> str:
    partial = " PARTIAL (an unfinished run)." if info["partial"] else ""
    return (
        f"Run at commit {info['run_commit'][:10] or '?'} with config {info['config']} "
        f"(sha256 {info['config_sha256']}), task {info['task']}, {info['states']} states, "
        f"{info['trials']} trials; started {info['run_started']}, finished "
        f"{info['run_finished'] or '-'}; {info['machine']}; {info['versions']}. Report "
        f"written {info['report_written']} at commit {info['report_commit'][:10] or '?'}." + partial
    )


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
        method = METHODS.get(name) if name in METHODS.names() else None
        own = (
            {
                f.name: getattr(method, f.name)
                for f in dataclasses.fields(method)
                if f.name != "name"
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


def summary_lines(trials: pd.DataFrame) -> list[str]:
    lines = []
    for (method, setting), group in _groups(trials):
        ok = int((group["status"] == "ok").sum())
        failed = {s: int(n) for s, n in group["status"].value_counts().items() if s != "ok"}
        failures = ", ".join(f"{n} {s}" for s, n in failed.items()) or "none failed"
        over, severed = int(group["overstretched"].sum()), int(group["severed"].sum())
        distortion, registration = group["distortion_m2"], group["registration_s"]
        lines.append(
            f"{method_label(method)} ({method}{', ' + setting if setting else ''}): {over} of "
            f"{len(group)} trials overstretched the "
            f"rope, {severed} severed it; {ok} ran ok ({failures}); "
            + _median_text("distortion", distortion, 1e5, ".3g", "e-5 m^2")
            + ", "
            + _median_text("registration", registration, 1e3, ".0f", " ms")
            + "."
        )
    return lines


def _median_text(name: str, values: pd.Series, scale: float, spec: str, unit: str) -> str:
    measured = values.dropna()
    if measured.empty:
        return f"no {name} measured"
    counted = "" if len(measured) == len(values) else f" (of {len(measured)} measured)"
    return f"median {name} {scale * measured.median():{spec}}{unit}{counted}"


def unfinished_message(out: Path, info: dict) -> str:
    """What an unfinished run lacks, and the command that resumes it."""
    done = 0
    if (out / "rows.csv").exists():
        try:
            rows = trials_frame(out / "rows.csv", torn_tail=True)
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
    words = []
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
        info = read_json(out / "run.json")
    except FolderError as error:
        raise ReportError(str(error)) from None
    if info and "finished" not in info and not partial:
        raise ReportError(unfinished_message(out, info))
    partial = partial and bool(info) and "finished" not in info
    trials = load_trials(out, partial=partial)
    config, demo = _run_config(out, info)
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

    rope_length_m = (config.simulation.rope if config else RopeConfig()).length_m
    with_paper = config is None or config.task == "straighten"
    grid_states = len(config.grid) if config else PAPER_TRIALS
    table = table1(trials, with_paper, grid_states)
    source = provenance(out, info, trials, partial)
    for key, value in source.items():
        table[key] = value
    table.to_csv(scratch / "table1.csv", index=False)
    markdown = table1_markdown(table, source)
    (scratch / "table1.md").write_text(markdown)
    names = ["table1.csv", "table1.md"]
    if config is not None:
        parameters_table(config).to_csv(scratch / "parameters.csv", index=False)
        names.append("parameters.csv")
    figures = scratch / "figures"
    figures.mkdir()
    drawn = plots.row_figures(trials, rope_length_m, figures)
    notes = []
    showcase = plots.showcase_trial(trials)
    if config is None or demo is None:
        notes.append(
            "The trial figures need the run's run.json and demos/; this folder lacks them."
        )
    elif showcase is None:
        notes.append("No trial ran ok with every method, so no trial is shown.")
    elif unknown := sorted(set(trials["method"]) - set(METHODS.names())):
        notes.append(f"No trial is replayed: methods {', '.join(unknown)} are not registered.")
    else:
        methods = list(dict.fromkeys(trials["method"]))
        drawn += plots.trial_figures(showcase, methods, config, demo, figures)
    if not with_paper:
        notes.append(f"The paper's Table I is for the straighten task, not {config.task}.")
    report = ["# Benchmark report" + (" (partial)" if partial else ""), ""]
    report += [f"- {line}" for line in summary_lines(trials)] + [""]
    report += ["## Table I", "", markdown]
    report += [f"_{note}_\n" for note in notes]
    report += ["## Figures", ""]
    for path, caption in drawn:
        report += [f"![{path.stem}](figures/{path.name})", "", caption, ""]
    report += ["## Provenance", ""]
    report += [f"- {key}: {value}" for key, value in source.items()] + [""]
    (scratch / "report.md").write_text("\n".join(report))
    (scratch / "README.md").write_text(folder_readme())
    return [*names, "figures", "report.md", "README.md"]


def _move_into(scratch: Path, out: Path, names: list[str]) -> list[Path]:
    written = []
    for name in names:
        target = out / name
        if target.is_dir():
            shutil.rmtree(target)
        (scratch / name).replace(target)
        written += sorted(target.iterdir()) if target.is_dir() else [target]
    return written


def folder_readme() -> str:
    """The README of a run folder: its files and the columns of its rows."""
    described = dict(COLUMN_DOCS)
    columns = "\n".join(f"- `{c}`: {described.get(c, '')}" for c in COLUMNS)
    return FOLDER_README.format(columns=columns)


COLUMN_DOCS = {
    "trial_id": "the state's index in the grid (x slowest, theta_c fastest)",
    "task": "the task's name",
    "method": "the method's name (`parameters.csv` gives its settings)",
    "p0_x_m": "root position P0, x (m)",
    "p0_y_m": "root position P0, y (m)",
    "theta0_deg": "root heading theta0 (deg)",
    "l0_m": "length of the first side L0 (m)",
    "theta_c_deg": "interior corner angle theta_c (deg)",
    "noise_std_m": "standard deviation of the observation's Gaussian noise (m)",
    "drop_fraction": "share of the rope's nodes the observation drops (the root is always seen)",
    "setting": "the values of the config's swept settings for this trial, e.g. "
    "`noise_std_m=0.002; drop_fraction=0.2`; empty without a sweep",
    "registration_s": "the method's registration (shared with the methods declaring the same "
    "one) plus its own transfer (s)",
    "distortion_m2": "objective of Eq. (1) registering the demonstration's final shape onto the "
    "trial's, both in their root's frame, with the run's registration settings (m^2)",
    "paper_distortion_m2": "the same with the paper's plain algorithm (no affine "
    "regularisation, one start), the measure of the paper's Table I (m^2)",
    "max_gripper_distance_m": "largest distance between the grippers along the plan (m)",
    "overstretched": "True when that distance exceeds the rope's length (the paper's criterion)",
    "max_executed_distance_m": "largest gripper distance the simulation reached (m)",
    "severed": "True when the simulated rope severed",
    "severed_frame": "the waypoint being approached when it severed; empty if it did not",
    "grasp_index": "the rope node the free arm grasped (0 = root)",
    "ik_max_error_m": "largest IK tracking error (m)",
    "sim_steps": "simulation steps",
    "status": "ok, unreachable, unplannable, sim_error, error, or worker_died (the worker "
    "process died running the state; a resumed run tries it again)",
    "error": "the error's message where status is not ok",
    "wall_s": "wall time of the trial (s)",
    "config_id": "fingerprint of the config that ran the trial (all of it but the subset of "
    "trials); a resumed run refuses rows of another",
}

FOLDER_README = """# A run of tsmrpm-bench

A *state* is a grid point (P0, theta0, L0, theta_c), named by its index `trial_id`; a *trial*
is a state planned by one method and simulated: one row of `trials.csv`.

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
(`tsmrpm_bench.rows.read_rows`): there `overstretched` and `severed` are 0/1,
`severed_frame` is -1 when the rope did not sever, `distortion` is `distortion_m2`, and
`paper_distortion_m2` is absent.
"""


def _run_config(out: Path, info: dict) -> tuple[BenchConfig | None, Demonstration | None]:
    if not info:
        return None, None
    try:
        config = BenchConfig.from_dict(info["config"])
    except (TypeError, KeyError, ValueError):  # a config of an older version of the harness
        return None, None
    try:
        load_plugins(config.plugins)
    except PluginError as error:
        raise ReportError(
            f"{out / 'run.json'}: the run's plug-ins cannot be loaded: {error}"
        ) from None
    demo_path = out / "demos" / f"{config.task}.npz"
    if not demo_path.exists():
        return config, None
    try:
        return config, Demonstration.load(demo_path)[0]
    except DemonstrationError as error:
        raise ReportError(str(error)) from None


def _grid_size(config: dict) -> int:
    grid = config.get("grid") or {}
    return int(np.prod([len(v) for v in grid.values()])) if grid else 0


def _git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _integer(value) -> str:
    return "" if pd.isna(value) else str(int(value))
