"""The paper's figures: its plots of the rows (Fig. 8-style rates and distortions against
each grid parameter, the distributions, the gripper distances, the rates against the
observation's noise), drawn from the rows alone, and its showcase trial, replayed.

`report_figures` is the report's part of a task with the paper's scores (`PaperScores`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS
from tsmrpm_bench.methods import method_label
from tsmrpm_bench.report.figures import Figures, replayable, replays
from tsmrpm_bench.report.plots import (
    Showcase,
    and_names,
    count_text,
    plt,
    save,
    series,
    settings_of,
    style_axes,
    swept_text,
)
from tsmrpm_bench.sim.config import RopeConfig
from tsmrpm_bench.statistics import wilson_interval

# The method whose typical failure the showcase trial shows: the paper's Fig. 6 and 7.
SHOWCASE_METHOD = "tps-rpm"
# The files of the showcase's replay, named where they are left out.
SHOWCASE_FILES = ("trial.png", "tangent_graphs.png", "final_shapes.png")


def report_figures(trials: pd.DataFrame, config, demo, folder: Path, conditions) -> Figures:
    """The paper's figures of a run: its row plots, and the showcase trial replayed with every
    method (which needs PyBullet, the run's config and its demonstration)."""
    rope_length_m = (config.simulation.rope if config else RopeConfig()).length_m
    drawn = row_figures(trials, rope_length_m, folder, conditions.shared_registration)
    shown = showcase(trials)
    if blocked := replayable(config, demo, trials, SHOWCASE_FILES, shown):
        return Figures(tuple(drawn), (blocked,))
    assert shown is not None  # else `replayable` says why
    methods = list(dict.fromkeys(trials["method"]))
    drawn += replays().trial_figures(shown.trial_id, methods, config, demo, folder, shown.why)
    return Figures(tuple(drawn))


STATE_LABELS = {
    "p0_x_m": r"$P_0^x$ (m)",
    "p0_y_m": r"$P_0^y$ (m)",
    "theta0_deg": r"$\theta_0$ (deg)",
    "l0_m": r"$L_0$ (m)",
    "theta_c_deg": r"$\theta_c$ (deg)",
}
# Parameters that move the whole scene with the root: the arms' fixture moves too.
ROOT_POSE_COLUMNS = ("p0_x_m", "p0_y_m", "theta0_deg")
ROOT_POSE_NAMES = {"p0_x_m": "P0's x", "p0_y_m": "P0's y", "theta0_deg": "theta0"}
STATE_COLUMNS = tuple(column.name for column in ROPE_STATE_COLUMNS)


def row_figures(
    trials: pd.DataFrame, rope_length_m: float, figures: Path, shared_registration: bool = False
) -> list:
    """The figures drawn from the rows alone (and, for rows of several observation settings,
    the rates against them). A sweep's figures draw each (method, setting) on its own.
    `shared_registration`: whether every method of a trial plans from one registration and
    registers nothing more (then their times differ only by their transfer)."""
    drawn = [
        by_parameter(trials, figures / "by_parameter.png"),
        distributions(trials, figures / "distributions.png", shared_registration),
        gripper_distance(trials, rope_length_m, figures / "gripper_distance.png"),
    ]
    if _observation_settings(trials) > 1:
        drawn.append(by_observation(trials, figures / "by_observation.png"))
    return drawn


def _observation_settings(trials: pd.DataFrame) -> int:
    if not {"noise_std_m", "drop_fraction"} <= set(trials):
        return 1
    return len(trials[["noise_std_m", "drop_fraction"]].drop_duplicates())


OBSERVATION = ("noise_std_m", "drop_fraction")  # the swept keys by_observation's axes draw


def by_observation(trials: pd.DataFrame, path: Path):
    """Overstretch rate (Wilson intervals) and median distortion (IQR band) against the noise,
    per method, a column per drop fraction."""
    drops = sorted(trials["drop_fraction"].unique())
    fig, axes = plt.subplots(
        2, len(drops), figsize=(6.5 * len(drops), 8), sharey="row", squeeze=False,
        constrained_layout=True,
    )  # fmt: skip
    for drop, (top, bottom) in zip(drops, axes.T, strict=True):
        for label, style, group in series(trials[trials["drop_fraction"] == drop], OBSERVATION):
            by = group.groupby("noise_std_m")
            counts = by["overstretched"].agg(lambda s: int(s.fillna(False).sum()))
            sizes = by.size()
            bounds = np.array([wilson_interval(c, n) for c, n in zip(counts, sizes, strict=True)])
            noise_mm = 1e3 * counts.index.to_numpy()
            rate = 100 * counts / sizes
            top.errorbar(
                noise_mm, rate, yerr=[rate - 100 * bounds[:, 0], 100 * bounds[:, 1] - rate],
                capsize=3, label=f"{label} (n = {count_text(sizes)})", **style,
            )  # fmt: skip
            ok = group[group["status"] == "ok"].groupby("noise_std_m")["distortion_m2"]
            if len(ok):
                median, q1, q3 = (1e5 * ok.quantile(q) for q in (0.5, 0.25, 0.75))
                bottom.plot(1e3 * median.index, median, label=label, **style)
                bottom.fill_between(1e3 * median.index, q1, q3, alpha=0.2, color=style["color"])
        title = f"{100 * drop:.0f}% of points dropped"
        style_axes(top, title, "noise sd (mm)", "overstretched (%)")
        style_axes(bottom, "", "noise sd (mm)", r"distortion ($10^{-5}$ m$^2$), ok trials")
        bottom.set_yscale("log")
    for panel in (axes[0, 0], axes[1, 0]):
        if panel.get_legend_handles_labels()[0]:
            panel.legend()
    caption = (
        "Overstretch rate with 95% Wilson intervals (top) and median distortion of the trials "
        "that ran ok with its interquartile band (bottom) against the observation's Gaussian "
        "noise, per method, one column per fraction of dropped points; n in the legend is the "
        "trials per point. Every setting of a state sees the same random draws, scaled."
    ) + swept_text(trials, OBSERVATION)
    return save(fig, path), caption


def by_parameter(trials: pd.DataFrame, path: Path):
    fig, axes = plt.subplots(
        2, len(STATE_COLUMNS), figsize=(19, 7.5), sharey="row", constrained_layout=True
    )
    flat_columns: list[str] = []
    uneven_columns: list[str] = []
    for column, (top, bottom) in zip(STATE_COLUMNS, axes.T, strict=True):
        counts_per_point, flat = [], True
        for label, style, group in series(trials):
            by = group.groupby(column)
            counts = by["overstretched"].agg(lambda s: int(s.fillna(False).sum()))
            sizes = by.size()
            counts_per_point.append(sizes)
            bounds = np.array([wilson_interval(c, n) for c, n in zip(counts, sizes, strict=True)])
            rate = 100 * counts / sizes
            flat = flat and bool(np.allclose(rate, rate.iloc[0]))
            top.errorbar(
                rate.index,
                rate,
                yerr=np.clip([rate - 100 * bounds[:, 0], 100 * bounds[:, 1] - rate], 0, None),
                capsize=3,
                label=label,
                **style,
            )
            ok = group[group["status"] == "ok"]
            quartiles = 1e5 * ok.groupby(column)["distortion_m2"].quantile([0.25, 0.5, 0.75])
            quartiles = quartiles.unstack()
            if len(quartiles):
                bottom.plot(quartiles.index, quartiles[0.5], label=label, **style)
                bottom.fill_between(
                    quartiles.index,
                    quartiles[0.25],
                    quartiles[0.75],
                    alpha=0.2,
                    color=style["color"],
                )
        n_text = f"n = {count_text(pd.concat(counts_per_point))}"
        if column in ROOT_POSE_COLUMNS and trials[column].nunique() > 1:
            (flat_columns if flat else uneven_columns).append(column)
        note = "\n(flat: the arms' fixture moves with the root)" if column in flat_columns else ""
        title = f"{n_text} trials per point{note}"
        style_axes(top, title, STATE_LABELS[column], "overstretched (%)")
        style_axes(bottom, "", STATE_LABELS[column], r"distortion ($10^{-5}$ m$^2$)")
        bottom.set_yscale("log")
    for panel in (axes[0, 0], axes[1, 0]):
        if panel.get_legend_handles_labels()[0]:  # no distortion line when no trial ran ok
            panel.legend(fontsize=8)
    fig.suptitle(
        "Overstretch rate (95% Wilson intervals) and median distortion (band: IQR) by each "
        "state parameter"
    )
    caption = (
        "Overstretch rate with 95% Wilson intervals (top) and median distortion with its "
        "interquartile band (bottom) per value of each state parameter; n is the trials per "
        "point of each line. The arms stand on a fixture that moves with the root, so P0 and "
        "theta0 move the whole scene and only the rope's shape (L0, theta_c) changes a plan "
        "relative to the root"
        + (f"; the rates are flat in {_names(flat_columns)}" if flat_columns else "")
        + (
            f"; over this run's trials the rates are not flat in {_names(uneven_columns)}"
            if uneven_columns
            else ""
        )
        + "."
        + swept_text(trials)
    )
    return save(fig, path), caption


def _names(columns: list[str]) -> str:
    return and_names([ROOT_POSE_NAMES[column] for column in columns])


def distributions(trials: pd.DataFrame, path: Path, shared_registration: bool = False):
    """Histograms of the distortions and the registration times; `shared_registration`:
    whether the methods of a trial plan from one registration and register nothing more."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    ok = trials[trials["status"] == "ok"]
    measures = [
        ("distortion_m2", "distortion, run's settings"),
        ("paper_distortion_m2", "the paper's measure (plain algorithm)"),
    ]
    for ax, (column, title) in zip(axes[0], measures, strict=True):
        values = ok[column] if column in ok else pd.Series(dtype=float)
        positive = values[values > 0]
        if len(positive):
            bins = np.logspace(np.log10(positive.min()), np.log10(positive.max()) + 1e-9, 50)
            for label, style, group in series(ok):
                drawn = group[column][group[column] > 0]
                ax.hist(
                    1e5 * drawn,
                    bins=1e5 * bins,
                    alpha=0.6,
                    color=style["color"],
                    histtype="stepfilled" if style["linestyle"] == "-" else "step",
                    linestyle=style["linestyle"],
                    label=f"{label} (n = {len(drawn)})",
                )
            ax.set_xscale("log")
            ax.legend(fontsize=8)
        style_axes(
            ax, f"Shape distortion: {title}", r"distortion ($10^{-5}$ m$^2$, log scale)", "trials"
        )
    fastest = trials.groupby("trial_id")["registration_s"].min().dropna()
    names = and_names([method_label(m) for m in dict.fromkeys(trials["method"])])
    axes[1, 0].hist(1e3 * fastest, bins=50, color="gray")
    unit = "trial" if len(set(settings_of(trials))) > 1 else "state"
    title = (
        f"Registration time per {unit}, shared by {names}"
        if shared_registration
        else f"Registration time of each {unit}'s fastest method"
    )
    style_axes(axes[1, 0], f"{title} (n = {len(fastest)})", "registration (ms)", f"{unit}s")
    excess = trials["registration_s"] - trials.groupby("trial_id")["registration_s"].transform(
        "min"
    )
    for label, style, group in series(trials.assign(excess_ms=1e3 * excess)):
        drawn = group["excess_ms"].dropna()
        axes[1, 1].hist(
            drawn,
            bins=50,
            alpha=0.6,
            color=style["color"],
            histtype="stepfilled" if style["linestyle"] == "-" else "step",
            linestyle=style["linestyle"],
            label=f"{label} (n = {len(drawn)})",
        )
    axes[1, 1].legend(fontsize=8)
    style_axes(
        axes[1, 1],
        "What differs: each method's time above the " + unit + "'s fastest",
        f"registration + transfer - the {unit}'s fastest (ms)",
        "trials",
    )
    if shared_registration:
        bottom = (
            f"Bottom: the methods share one registration per {unit}, so its time is one "
            f"distribution (left, the {unit}'s fastest method: the registration plus the "
            f"smallest transfer); what differs between {names} is their transfer (right)."
        )
    else:
        bottom = (
            f"Bottom: the registration time of each {unit}'s fastest method (left) and each "
            "method's time above it (right); not every method here plans from one shared "
            "registration alone, so what differs is more than their transfer."
        )
    caption = (
        "Top: distortion per trial, with the run's registration settings (a sweep's first "
        f"listed) and with the paper's plain algorithm. {bottom}" + swept_text(trials)
    )
    return save(fig, path), caption


def gripper_distance(trials: pd.DataFrame, rope_length_m: float, path: Path):
    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    for label, style, group in series(trials):
        values = np.sort(group["max_gripper_distance_m"].dropna().to_numpy())
        if len(values):
            ax.step(
                100 * values,
                np.arange(1, len(values) + 1) / len(values),
                where="post",
                color=style["color"],
                linestyle=style["linestyle"],
                label=f"{label} (n = {len(values)})",
            )
    ax.axvline(
        100 * rope_length_m, color="k", ls="--", label=f"rope length ({100 * rope_length_m:g} cm)"
    )
    style_axes(
        ax,
        "Largest gripper distance along each plan (ECDF)",
        "largest gripper distance (cm)",
        "fraction of trials at or below",
    )
    ax.legend(loc="upper left")
    caption = (
        "Empirical distribution of each plan's largest gripper distance; right of the dashed "
        "rope length the plan overstretches the rope (the paper's criterion)."
    ) + swept_text(trials)
    return save(fig, path), caption


def showcase_trial(trials: pd.DataFrame, method: str = SHOWCASE_METHOD) -> int | None:
    """The id of `showcase`'s trial; None if there is none."""
    shown = showcase(trials, method)
    return None if shown is None else shown.trial_id


def showcase(trials: pd.DataFrame, method: str = SHOWCASE_METHOD) -> Showcase | None:
    """The typical failure: a trial every method ran ok in which `method` (else the first
    method that ever overstretched) overstretched and severed the rope, the one whose largest
    gripper distance is nearest the median of its overstretched trials; else an overstretched
    one; where no plan overstretched, the same among the severed ones; else the first trial
    every method ran ok; None if there is none."""
    ok = trials.groupby("trial_id")["status"].agg(lambda s: bool((s == "ok").all()))
    candidates = set(ok[ok].index)
    if not candidates:
        return None
    failure = "overstretched"
    stretched = trials[trials["overstretched"].fillna(False).astype(bool)]
    if stretched.empty:  # no plan overstretched: the failure is a rope that severed anyway
        failure = "severed"
        stretched = trials[trials["severed"].fillna(False).astype(bool)]
    if method not in set(stretched["method"]) and len(stretched):
        method = stretched["method"].iloc[0]
    stretched = stretched[(stretched["method"] == method) & stretched["trial_id"].isin(candidates)]
    if stretched.empty:
        return Showcase(
            int(min(candidates)),
            "with the smallest id that every method ran ok, no method having "
            + ("overstretched or severed the rope" if failure == "severed" else failure)
            + " in one",
        )
    median = stretched["max_gripper_distance_m"].median()
    severed = stretched[stretched["severed"].fillna(False).astype(bool)]
    pool = severed if len(severed) else stretched
    nearest = (pool["max_gripper_distance_m"] - median).abs().sort_values(kind="stable")
    label = method_label(method)
    outcome = {
        "overstretched": "overstretched and severed" if len(severed) else "overstretched",
        "severed": "severed",
    }[failure]
    return Showcase(
        int(pool.loc[nearest.index[0], "trial_id"]),
        f"in which the {label} plan {outcome} the rope, its largest gripper distance "
        f"nearest the median of the {failure} {label} trials",
    )
