"""Comparing two runs: are their rows the same apart from timing, and how do Table I's
figures move?

Rows are matched on (trial_id, method), each run read through `rows.read_rows`, so a
folder written in an older row format compares with a new one. Every column both runs have
but the timing ones (`records.TIMING_COLUMNS`) and the config's fingerprint (`config_id`,
which names the configs rather than measuring anything; the summary says when it differs)
is compared as the CSV holds it, so
"identical" means identical to the last digit; a column only one run has is listed as added
or removed, not counted as a difference. With `rtol` > 0, numeric cells within that relative
tolerance of each other count as equal (e.g. 1e-9 for a change that only reorders floating
point sums); the largest relative difference of each column is reported either way. The
figures are paired over the trials both runs have: per method the mean difference (B - A) of
registration time and of every score the rows' task declares a summary of (a "spread" over
the trials ok in both, a "rate" over all; the paper's task: distortion, overstretch,
severing), with a 95% interval (normal approximation, 1.96 standard errors), and for the
continuous figures the p-value of a two-sample Kolmogorov-Smirnov test of their
distributions in A and in B. A change meant to move rows without moving results (a cheaper
contact model, say) is judged by the
latter: chaotic trials (a rope pulled until it severs) differ trial by trial for any nudge,
while their distribution should not. Where the run.json beside each run's rows records a
different CPU (`machine.cpu`, what the registration was compiled for), the summary says so:
rows are reproduced bit for bit on one CPU, not across CPUs.
"""

from __future__ import annotations

import math
import warnings
from contextlib import suppress
from dataclasses import dataclass, field, replace
from pathlib import Path

from scipy import stats
from tsmrpm_bench.errors import UserError
from tsmrpm_bench.plugins import PluginError, load_plugins
from tsmrpm_bench.records import TIMING_COLUMNS
from tsmrpm_bench.run_folder import FolderError, RowsError, RunFolder, read_rows
from tsmrpm_bench.tasks import TASKS

# A figure compared per method: (column, label, scale, kind). The kind is the column's
# `records.Column.summary`: a "spread" over the trials ok in both runs, with the KS test; a
# "rate" over all, by its paired difference only. The registration time, every task's, is a
# "time": over all trials, with the KS test.
REGISTRATION_FIGURE = ("registration_s", "registration (ms)", 1e3, "time")


class CompareError(UserError, ValueError):
    """A run folder that cannot be compared."""


@dataclass(frozen=True)
class Difference:
    """Mean paired difference (B - A) of a figure with its 95% half-width, over n trials, and
    for a continuous figure the p-value of the two-sample Kolmogorov-Smirnov test of its
    distributions in A and in B over the same trials (None for a rate)."""

    mean: float
    half_width: float
    n: int
    ks_pvalue: float | None = None


@dataclass(frozen=True)
class Comparison:
    """The outcome of `compare_runs`.

    Attributes
    ----------
    only_a, only_b : list of (trial_id, method)
        Rows one run has and the other lacks.
    differing : list of (trial_id, method, column, value_a, value_b)
        Cells that differ (beyond `rtol`), timing columns excepted.
    largest_relative : {column: float}
        The largest relative difference of each numeric column's differing cells.
    rtol : float
    config_ids : (str, str)
        The configs' fingerprints in A's rows and in B's (empty for rows that carry none).
    added, removed : list of str
        Columns only B has, and only A has (not compared).
    figures : {method: {label: Difference}}
    """

    only_a: list[tuple[int, str]]
    only_b: list[tuple[int, str]]
    differing: list[tuple[int, str, str, str, str]]
    added: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    figures: dict[str, dict[str, Difference]] = field(default_factory=dict)
    largest_relative: dict[str, float] = field(default_factory=dict)
    rtol: float = 0.0
    config_ids: tuple[str, str] = ("", "")
    cpus: tuple[str, str] = ("", "")  # what each run's registration was compiled for

    @property
    def identical(self) -> bool:
        return not (self.only_a or self.only_b or self.differing)


def _ks_pvalue(a_values, b_values) -> float:
    """The two-sample Kolmogorov-Smirnov p: exact for small samples, the asymptotic one where
    SciPy's exact computation fails (it then says so in a RuntimeWarning, which is not the
    comparison's to print)."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="ks_2samp: Exact calculation unsuccessful", category=RuntimeWarning
        )
        return float(stats.ks_2samp(a_values, b_values).pvalue)


def compare_runs(run_a: Path, run_b: Path, rtol: float = 0.0) -> Comparison:
    """Compare the trials.csv of two run folders (or two trials.csv files); numeric cells
    within `rtol` of each other (relative) count as equal."""
    if not (math.isfinite(rtol) and rtol >= 0):
        raise CompareError(f"Expected `rtol` to be a finite number >= 0, got {rtol!r}.")
    columns_a, rows_a = _rows(Path(run_a))
    columns_b, rows_b = _rows(Path(run_b))
    common = sorted(rows_a.keys() & rows_b.keys())
    skipped = (*TIMING_COLUMNS, "config_id")
    compared = [c for c in columns_a if c in columns_b and c not in skipped]
    differing = []
    largest: dict[str, float] = {}
    for key in common:
        for column in compared:
            a, b = rows_a[key].get(column, ""), rows_b[key].get(column, "")
            if a == b:
                continue
            relative = _relative(a, b)
            if relative is not None:
                largest[column] = max(largest.get(column, 0.0), relative)
                if relative <= rtol:
                    continue
            differing.append((*key, column, a, b))
    figures: dict[str, dict[str, Difference]] = {}
    compared_figures = [f for f in _figures(Path(run_a), rows_a)
                        if f[0] in columns_a and f[0] in columns_b]  # fmt: skip
    for method in sorted({method for _, method in common}):
        keys = [key for key in common if key[1] == method]
        figures[method] = {}
        for column, label, scale, kind in compared_figures:
            pairs = [(rows_a[k], rows_b[k]) for k in keys]
            if kind == "spread":
                pairs = [(a, b) for a, b in pairs if a["status"] == b["status"] == "ok"]
            values = [
                (scale * _value(a[column]), scale * _value(b[column]))
                for a, b in pairs
                if _number(a.get(column)) and _number(b.get(column))
            ]
            difference = _paired([b - a for a, b in values])
            if kind != "rate" and len(values) > 1:
                a_values, b_values = zip(*values, strict=True)
                ks_pvalue = _ks_pvalue(a_values, b_values)
                difference = replace(difference, ks_pvalue=ks_pvalue)
            figures[method][label] = difference
    return Comparison(
        only_a=sorted(rows_a.keys() - rows_b.keys()),
        only_b=sorted(rows_b.keys() - rows_a.keys()),
        differing=differing,
        added=[c for c in columns_b if c not in columns_a],
        removed=[c for c in columns_a if c not in columns_b],
        figures=figures,
        largest_relative=largest,
        rtol=rtol,
        config_ids=(_ids(rows_a), _ids(rows_b)),
        cpus=(_cpu(Path(run_a)), _cpu(Path(run_b))),
    )


def _figures(
    run: Path, rows: dict[tuple[int, str], dict[str, str]]
) -> tuple[tuple[str, str, float, str], ...]:
    """The figures compared: the registration time, then every score the rows' task declares
    a summary of, a "spread" in the unit its table shows and a "rate" in %. Only the
    registration time where the task is not known here (a plug-in of the run that cannot be
    loaded, or rows without their run.json)."""
    first: dict[str, str] = next(iter(rows.values()), {})
    task_name = first.get("task")
    try:
        info = RunFolder(run if run.is_dir() else run.parent).info()
        load_plugins(tuple((info.get("config") or {}).get("plugins", ())))
        task = TASKS.get(str(task_name))
    except (FolderError, PluginError):
        return (REGISTRATION_FIGURE,)
    scores = [
        (c.name, f"{c.heading} ({c.unit})" if c.unit else c.heading, c.scale, c.summary)
        if c.summary == "spread"
        else (c.name, f"{c.heading} (%)", 1e2, c.summary)
        for c in task.scores
        if c.summary
    ]
    return (REGISTRATION_FIGURE, *scores)


def _cpu(path: Path) -> str:
    """The CPU recorded in the run.json beside a run's rows ("" if none is, or it is unread)."""
    with suppress(FolderError):
        machine = RunFolder(path if path.is_dir() else path.parent).info().get("machine")
        if isinstance(machine, dict):
            return str(machine.get("cpu", ""))
    return ""


def _ids(rows: dict[tuple[int, str], dict[str, str]]) -> str:
    return ", ".join(sorted({row.get("config_id", "") for row in rows.values()} - {""}))


def summary(comparison: Comparison, run_a: Path, run_b: Path, listed: int = 20) -> str:
    """The comparison as text: identity first, then the differing cells, then the figures."""
    lines = [f"A = {run_a}", f"B = {run_b}"]
    id_a, id_b = comparison.config_ids
    if id_a and id_b and id_a != id_b:
        lines.append(f"the runs' configs differ (config_id {id_a} in A, {id_b} in B)")
    cpu_a, cpu_b = comparison.cpus
    if cpu_a and cpu_b and cpu_a != cpu_b:
        lines.append(
            f"the runs were compiled for different CPUs ({cpu_a} in A, {cpu_b} in B): their "
            "rows may differ in the last digits, and by more where a trial is chaotic"
        )
    within = f" to a relative {comparison.rtol:g}" if comparison.rtol else ""
    if comparison.identical:
        lines.append(
            f"rows identical{within} apart from the timing columns ({', '.join(TIMING_COLUMNS)})"
        )
    else:
        lines.append("rows differ:")
        for name, keys in (("only in A", comparison.only_a), ("only in B", comparison.only_b)):
            if keys:
                lines.append(f"  {len(keys)} rows {name}: {_keys(keys, listed)}")
        if comparison.differing:
            by_column: dict[str, set[int]] = {}
            for trial_id, _, column, _, _ in comparison.differing:
                by_column.setdefault(column, set()).add(trial_id)
            for column, trials in sorted(by_column.items()):
                shown = ", ".join(str(t) for t in sorted(trials)[:listed])
                more = f" and {len(trials) - listed} more" if len(trials) > listed else ""
                lines.append(f"  {column}: differs in {len(trials)} states ({shown}{more})")
            for trial_id, method, column, a, b in comparison.differing[:listed]:
                lines.append(f"    trial {trial_id} {method} {column}: {a!r} -> {b!r}")
    if comparison.largest_relative:
        cells = [f"{c} {v:.1e}" for c, v in sorted(comparison.largest_relative.items())]
        lines.append("largest relative difference of the numeric cells: " + ", ".join(cells))
    for name, columns in (("added in B", comparison.added), ("removed in B", comparison.removed)):
        if columns:
            lines.append(f"columns {name} (not compared): {', '.join(columns)}")
    lines.append(
        "The task's scores, B - A (mean over paired trials, 95% interval; KS: p of the "
        "two-sample Kolmogorov-Smirnov test of the distributions):"
    )
    for method, figures in comparison.figures.items():
        cells = [
            f"{label} {d.mean:+.4g} ± {d.half_width:.2g} (n={d.n}"
            + (f", KS p={d.ks_pvalue:.2g})" if d.ks_pvalue is not None else ")")
            for label, d in figures.items()
        ]
        lines.append(f"  {method}: " + "; ".join(cells))
    return "\n".join(lines)


def _rows(path: Path) -> tuple[list[str], dict[tuple[int, str], dict[str, str]]]:
    try:
        columns, rows = read_rows(path)
    except RowsError as error:
        raise CompareError(str(error)) from None
    return columns, {(int(row["trial_id"]), row["method"]): row for row in rows}


def _value(text: str) -> float:
    booleans = {"True": 1.0, "False": 0.0}
    return booleans[text] if text in booleans else float(text)


def _number(text: str | None) -> bool:
    if text in ("True", "False"):
        return True
    try:
        return text not in (None, "") and math.isfinite(float(text))
    except ValueError:
        return False


def _relative(a: str, b: str) -> float | None:
    """|a - b| / max(|a|, |b|) of two numeric cells; None unless both are finite numbers."""
    if not (_number(a) and _number(b)):
        return None
    x, y = _value(a), _value(b)
    return abs(x - y) / max(abs(x), abs(y)) if x != y else 0.0


def _paired(deltas: list[float]) -> Difference:
    n = len(deltas)
    if n == 0:
        return Difference(float("nan"), float("nan"), 0)
    mean = sum(deltas) / n
    if n == 1:
        return Difference(mean, float("nan"), 1)
    variance = sum((d - mean) ** 2 for d in deltas) / (n - 1)
    return Difference(mean, 1.96 * math.sqrt(variance / n), n)


def _keys(keys: list[tuple[int, str]], listed: int) -> str:
    shown = ", ".join(f"{t}/{m}" for t, m in keys[:listed])
    return shown + (f" and {len(keys) - listed} more" if len(keys) > listed else "")
