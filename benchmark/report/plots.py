"""What the report's figures drawn from the rows alone share: pure functions of the rows
(matplotlib, Agg), with no simulator. A task's own plots use them (`paper.figures`); the
figures that replay a trial are in `report.replays`.

Each figure function returns ``(path, caption)``; the captions go into report.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from tsmrpm_bench.methods import method_label  # noqa: E402


def count_text(sizes: pd.Series) -> str:
    """'12', or '2..6' where the points hold different counts of trials."""
    low, high = int(sizes.min()), int(sizes.max())
    return f"{low}" if low == high else f"{low}..{high}"


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
LINESTYLES = ("-", "--", ":", "-.")


def settings_of(trials: pd.DataFrame) -> pd.Series:
    """Each row's swept setting ("noise_std_m=0.002; lam0=0.5"; "" without a sweep)."""
    if "setting" not in trials:
        return pd.Series("", index=trials.index)
    return trials["setting"].fillna("").astype(str)


def without(setting: str, keys: tuple[str, ...]) -> str:
    """`setting` without the swept `keys` ("noise_std_m=0.002; lam0=0.5" -> "lam0=0.5")."""
    parts = [part for part in setting.split("; ") if part and part.split("=", 1)[0] not in keys]
    return "; ".join(parts)


def series(trials: pd.DataFrame, drop: tuple[str, ...] = ()):
    """(label, style, rows) per method and swept setting (but the swept `drop` keys, which a
    figure draws as an axis), in the rows' order: a method's colour, a setting's marker and
    line style, the setting in the label."""
    settings = settings_of(trials).map(lambda setting: without(setting, drop))
    methods = list(dict.fromkeys(trials["method"]))
    values = list(dict.fromkeys(settings))
    for (method, setting), group in trials.assign(_setting=settings).groupby(
        ["method", "_setting"], sort=False
    ):
        m, k = methods.index(method), values.index(setting)
        style = {
            "color": f"C{m % 10}",
            "marker": MARKERS[k % len(MARKERS)],
            "linestyle": LINESTYLES[k % len(LINESTYLES)],
        }
        label = method_label(method) + (f", {setting}" if setting else "")
        yield label, style, group.drop(columns="_setting")


def swept_text(trials: pd.DataFrame, drop: tuple[str, ...] = ()) -> str:
    """' One line per method and swept setting (the setting in the legend).' for a sweep."""
    if len(set(settings_of(trials).map(lambda setting: without(setting, drop)))) < 2:
        return ""
    return " One line per method and swept setting (the setting in the legend)."


def and_names(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


@dataclass(frozen=True)
class Showcase:
    """The trial the report replays, and why it is the one: `why` completes "the trial
    ..." ("in which TPS-RPM overstretched and severed the rope, ...")."""

    trial_id: int
    why: str


def style_axes(ax, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def save(fig, path: Path, tight: bool = False) -> Path:
    """Save `fig` at 110 dpi (`tight`: cropped to what is drawn, with a small pad)."""
    if tight:
        fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.08)
    else:
        fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def task_trial(trials: pd.DataFrame, score: str) -> Showcase | None:
    """A trial every method ran ok in which the methods disagree on the task's rate `score`
    (the smallest such id), else the smallest id every method ran ok; None if none did."""
    ok = trials.groupby("trial_id")["status"].agg(lambda s: bool((s == "ok").all()))
    candidates = sorted(ok[ok].index)
    if not candidates:
        return None
    chosen = trials[trials["trial_id"].isin(candidates)]
    split = chosen.groupby("trial_id")[score].agg(lambda s: s.fillna(False).astype(bool).nunique())
    disagreeing = [int(t) for t in split[split > 1].index]
    if disagreeing:
        return Showcase(disagreeing[0], f"the first trial in which the methods differ in {score}")
    alike = f"the first trial every method ran ok, all alike in {score}"
    return Showcase(int(candidates[0]), alike)
