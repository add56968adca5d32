"""The report's tables, built from the columns the task and the observation model declare:
per method (and swept setting) each summarised score's spread or rate, the registration time,
the statuses, and the reference's rows (the paper's, for its tasks) beside them.
"""

from __future__ import annotations

import pandas as pd
from tsmrpm_bench.methods import method_label
from tsmrpm_bench.plugins import hook
from tsmrpm_bench.records import Column, ObservationModel
from tsmrpm_bench.report.conditions import Conditions, provenance_line
from tsmrpm_bench.statistics import wilson_interval
from tsmrpm_bench.tasks import RopeTask, Task

GENERIC_NOTE = (
    "Rates are the share of a method's trials with a 95% Wilson interval in brackets and the "
    "count in parentheses; mean ± sd and median [IQR] are over the trials that ran ok "
    "(registration time over all). The task's columns are described in the run folder's "
    "README.md."
)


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


def summarised(task: Task, model: type[ObservationModel] | None = None) -> tuple[Column, ...]:
    """The columns a table summarises: the task's scores, then what the observation `model`
    measures of itself (a camera's tracing; in the table where the rows hold it)."""
    measured = model.measured if model is not None else ()
    return tuple(column for column in (*task.scores, *measured) if column.summary)


def table1(
    trials: pd.DataFrame,
    task: Task,
    model: type[ObservationModel] | None = None,
    reference_rows: list[dict] | tuple = (),
    grid_states: int | None = None,
) -> pd.DataFrame:
    """Per method (and swept setting): n, registration time (ms), and each score the task
    summarises: a "spread" score's mean, sd, median and quartiles over the trials that ran
    ok, a "rate" score's count and rate over all trials with a 95% Wilson interval; the ok
    rate and the trials per status (the scores of `task` and the measures of the observation
    `model`); then the `reference_rows` (the paper's, `Task.reference`). `grid_states`: the
    states the run's config names."""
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
            "states_of_grid": f"{states} of {grid_states}" if grid_states else f"{states}",
            **_spread("registration_ms", group["registration_s"], 1e3),
        }
        for column in summarised(task, model):
            if column.name not in group:
                continue
            if column.summary == "spread":
                row.update(_spread(column.name, ok[column.name], 1.0))
            else:
                row.update(_rate_cells(column.name, group[column.name]))
        row.update(_rate_cells("ok", group["status"] == "ok"))
        row.update({f"status_{s}": int((group["status"] == s).sum()) for s in statuses})
        rows.append(row)
    rows += list(reference_rows)
    table = pd.DataFrame(rows)
    rates = [c.name for c in summarised(task, model) if c.summary == "rate"]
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
    task: Task,
    model: type[ObservationModel] | None = None,
    provenance: dict | None = None,
    conditions: Conditions | None = None,
) -> str:
    """The table as Markdown, its notes under it (what its figures are, how the run differs
    from its task's reference: `conditions`), and the run's provenance if given."""
    scores = [c for c in summarised(task, model) if f"{c.name}_mean" in table or c.name in table]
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
    notes = table_notes(table, task, conditions or Conditions(), provenance)
    if provenance:
        notes.append(provenance_line(provenance))
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


def table_notes(
    table: pd.DataFrame, task: Task, conditions: Conditions, provenance: dict | None
) -> list[str]:
    """The table's notes, each true of the run: what its figures are, what a registration
    time holds, how the run differs from its task's reference (configs/paper.toml for the
    paper's tasks), and why the reference's rows are left out or what part of the
    reference's states the run covers."""
    reference = hook(task, "reference", RopeTask)
    note = reference.table_note(conditions.swept_registration) if reference else GENERIC_NOTE
    notes = [f"{note} {conditions.registration_note}".rstrip()]
    if conditions.differences:
        notes.append(
            f"This run differs from {reference.file if reference else 'its reference'} in: "
            + "; ".join(conditions.differences)
            + "."
        )
    if conditions.reference_left_out:
        notes.append(conditions.reference_left_out)
    ours = table[table["source"] == "this run"]
    states = int(provenance["states"]) if provenance else None
    named = provenance.get("config_states") if provenance else None
    if states is not None and named and states < int(named):
        notes.append(
            f"This run covers {states} of the {named} states its config names (a run of "
            "some trials, `--trials` or `--limit`, or an unfinished one)."
        )
    beside = reference is not None and len(ours) and len(table) > len(ours)
    if beside and states != reference.states:
        covered = f"{states} of {reference.states} states" if states else "part"
        settings = int(provenance["settings"]) if provenance else 1
        trials = (
            f", {provenance['trials']} trials: each state under {settings} settings"
            if provenance and settings > 1
            else ""
        )
        notes.append(
            f"This run is a subset ({covered} of {reference.grid_name}{trials}); "
            f"{reference.rows_name} are over all {reference.states}."
        )
    return notes


def summary_lines(
    trials: pd.DataFrame, task: Task, model: type[ObservationModel] | None = None
) -> list[str]:
    """One line per method (and setting): its rates, ok count and medians."""
    lines = []
    for (method, setting), group in _groups(trials):
        ok = group[group["status"] == "ok"]
        failed = {s: int(n) for s, n in group["status"].value_counts().items() if s != "ok"}
        failures = ", ".join(f"{n} {s}" for s, n in failed.items()) or "none failed"
        parts = [
            f"{int(group[c.name].fillna(False).astype(bool).sum())} of {len(group)} trials "
            f"{c.heading}"
            for c in summarised(task, model)
            if c.summary == "rate" and c.name in group
        ]
        medians = [
            _median_text(c.heading, ok[c.name], c.scale, ".3g", f" {c.unit}".rstrip(), len(ok))
            for c in summarised(task, model)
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


def _integer(value) -> str:
    return "" if pd.isna(value) else str(int(value))
