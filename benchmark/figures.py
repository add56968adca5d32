"""The report's figures: pure functions of the rows (matplotlib, Agg), and the figures of one
showcase trial, replayed through the sweep's trial path.

Each function returns ``(path, caption)``; the captions go into report.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from tsmrpm_bench.config import BenchConfig  # noqa: E402
from tsmrpm_bench.demonstration import Demonstration  # noqa: E402
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS  # noqa: E402
from tsmrpm_bench.methods import method_label  # noqa: E402
from tsmrpm_bench.sim.records import Cylinder  # noqa: E402
from tsmrpm_bench.sim.render import root_view_target, snapshot  # noqa: E402
from tsmrpm_bench.sim.scene import Scene  # noqa: E402
from tsmrpm_bench.statistics import wilson_interval  # noqa: E402
from tsmrpm_bench.tasks import TASKS, crossings_from_above  # noqa: E402
from tsmrpm_bench.trial import replay  # noqa: E402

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


def _n_text(sizes: pd.Series) -> str:
    """'12', or '2..6' where the points hold different counts of trials."""
    low, high = int(sizes.min()), int(sizes.max())
    return f"{low}" if low == high else f"{low}..{high}"


def by_observation(trials: pd.DataFrame, path: Path):
    """Overstretch rate (Wilson intervals) and median distortion (IQR band) against the noise,
    per method, a column per drop fraction."""
    drops = sorted(trials["drop_fraction"].unique())
    fig, axes = plt.subplots(
        2, len(drops), figsize=(6.5 * len(drops), 8), sharey="row", squeeze=False,
        constrained_layout=True,
    )  # fmt: skip
    for drop, (top, bottom) in zip(drops, axes.T, strict=True):
        for label, style, group in _series(trials[trials["drop_fraction"] == drop], OBSERVATION):
            by = group.groupby("noise_std_m")
            counts = by["overstretched"].agg(lambda s: int(s.fillna(False).sum()))
            sizes = by.size()
            bounds = np.array([wilson_interval(c, n) for c, n in zip(counts, sizes, strict=True)])
            noise_mm = 1e3 * counts.index.to_numpy()
            rate = 100 * counts / sizes
            top.errorbar(
                noise_mm, rate, yerr=[rate - 100 * bounds[:, 0], 100 * bounds[:, 1] - rate],
                capsize=3, label=f"{label} (n = {_n_text(sizes)})", **style,
            )  # fmt: skip
            ok = group[group["status"] == "ok"].groupby("noise_std_m")["distortion_m2"]
            if len(ok):
                median, q1, q3 = (1e5 * ok.quantile(q) for q in (0.5, 0.25, 0.75))
                bottom.plot(1e3 * median.index, median, label=label, **style)
                bottom.fill_between(1e3 * median.index, q1, q3, alpha=0.2, color=style["color"])
        _style(top, f"{100 * drop:.0f}% of points dropped", "noise sd (mm)", "overstretched (%)")
        _style(bottom, "", "noise sd (mm)", r"distortion ($10^{-5}$ m$^2$), ok trials")
        bottom.set_yscale("log")
    for panel in (axes[0, 0], axes[1, 0]):
        if panel.get_legend_handles_labels()[0]:
            panel.legend()
    caption = (
        "Overstretch rate with 95% Wilson intervals (top) and median distortion of the trials "
        "that ran ok with its interquartile band (bottom) against the observation's Gaussian "
        "noise, per method, one column per fraction of dropped points; n in the legend is the "
        "trials per point. Every setting of a state sees the same random draws, scaled."
    ) + _swept_text(trials, OBSERVATION)
    return _save(fig, path), caption


def _methods(trials: pd.DataFrame):
    return trials.groupby("method", sort=False)


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
LINESTYLES = ("-", "--", ":", "-.")


def _settings(trials: pd.DataFrame) -> pd.Series:
    """Each row's swept setting ("noise_std_m=0.002; lam0=0.5"; "" without a sweep)."""
    if "setting" not in trials:
        return pd.Series("", index=trials.index)
    return trials["setting"].fillna("").astype(str)


def _without(setting: str, keys: tuple[str, ...]) -> str:
    """`setting` without the swept `keys` ("noise_std_m=0.002; lam0=0.5" -> "lam0=0.5")."""
    parts = [part for part in setting.split("; ") if part and part.split("=", 1)[0] not in keys]
    return "; ".join(parts)


def _series(trials: pd.DataFrame, drop: tuple[str, ...] = ()):
    """(label, style, rows) per method and swept setting (but the swept `drop` keys, which a
    figure draws as an axis), in the rows' order: a method's colour, a setting's marker and
    line style, the setting in the label."""
    settings = _settings(trials).map(lambda setting: _without(setting, drop))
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


def _swept_text(trials: pd.DataFrame, drop: tuple[str, ...] = ()) -> str:
    """' One line per method and swept setting (the setting in the legend).' for a sweep."""
    if len(set(_settings(trials).map(lambda setting: _without(setting, drop)))) < 2:
        return ""
    return " One line per method and swept setting (the setting in the legend)."


def by_parameter(trials: pd.DataFrame, path: Path):
    fig, axes = plt.subplots(
        2, len(STATE_COLUMNS), figsize=(19, 7.5), sharey="row", constrained_layout=True
    )
    flat_columns: list[str] = []
    uneven_columns: list[str] = []
    for column, (top, bottom) in zip(STATE_COLUMNS, axes.T, strict=True):
        counts_per_point, flat = [], True
        for label, style, group in _series(trials):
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
        n_text = f"n = {_n_text(pd.concat(counts_per_point))}"
        if column in ROOT_POSE_COLUMNS and trials[column].nunique() > 1:
            (flat_columns if flat else uneven_columns).append(column)
        note = "\n(flat: the arms' fixture moves with the root)" if column in flat_columns else ""
        _style(top, f"{n_text} trials per point{note}", STATE_LABELS[column], "overstretched (%)")
        _style(bottom, "", STATE_LABELS[column], r"distortion ($10^{-5}$ m$^2$)")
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
        + _swept_text(trials)
    )
    return _save(fig, path), caption


def _names(columns: list[str]) -> str:
    return _and_names([ROOT_POSE_NAMES[column] for column in columns])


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
            for label, style, group in _series(ok):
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
        _style(
            ax, f"Shape distortion: {title}", r"distortion ($10^{-5}$ m$^2$, log scale)", "trials"
        )
    fastest = trials.groupby("trial_id")["registration_s"].min().dropna()
    names = _and_names([method_label(m) for m in dict.fromkeys(trials["method"])])
    axes[1, 0].hist(1e3 * fastest, bins=50, color="gray")
    unit = "trial" if len(set(_settings(trials))) > 1 else "state"
    title = (
        f"Registration time per {unit}, shared by {names}"
        if shared_registration
        else f"Registration time of each {unit}'s fastest method"
    )
    _style(axes[1, 0], f"{title} (n = {len(fastest)})", "registration (ms)", f"{unit}s")
    excess = trials["registration_s"] - trials.groupby("trial_id")["registration_s"].transform(
        "min"
    )
    for label, style, group in _series(trials.assign(excess_ms=1e3 * excess)):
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
    _style(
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
        f"listed) and with the paper's plain algorithm. {bottom}" + _swept_text(trials)
    )
    return _save(fig, path), caption


def _and_names(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def gripper_distance(trials: pd.DataFrame, rope_length_m: float, path: Path):
    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    for label, style, group in _series(trials):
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
    _style(
        ax,
        "Largest gripper distance along each plan (ECDF)",
        "largest gripper distance (cm)",
        "fraction of trials at or below",
    )
    ax.legend(loc="upper left")
    caption = (
        "Empirical distribution of each plan's largest gripper distance; right of the dashed "
        "rope length the plan overstretches the rope (the paper's criterion)."
    ) + _swept_text(trials)
    return _save(fig, path), caption


@dataclass(frozen=True)
class Showcase:
    """The trial the report replays, and why it is the one: `why` completes "the trial
    ..." ("in which TPS-RPM overstretched and severed the rope, ...")."""

    trial_id: int
    why: str


def showcase_trial(trials: pd.DataFrame, method: str = "tps-rpm") -> int | None:
    """The id of `showcase`'s trial; None if there is none."""
    shown = showcase(trials, method)
    return None if shown is None else shown.trial_id


def showcase(trials: pd.DataFrame, method: str = "tps-rpm") -> Showcase | None:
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


def trial_figures(
    trial_id: int,
    methods: list[str],
    config: BenchConfig,
    demo: Demonstration,
    figures: Path,
    why: str = "",
) -> list:
    """Replay the trial with each method; its frames, tangent graphs and final renders. `why`
    says why it is shown (`Showcase`)."""
    replays, images = {}, {}
    trial = config.trial(trial_id)
    name = f"State {trial.state_index}"
    if trial.setting or trial.trial_id != trial.state_index:
        name = f"Trial {trial_id} (state {trial.state_index}" + (
            f", {trial.setting})" if trial.setting else ")"
        )
    target = root_view_target(trial.state.root_pose, config.simulation.rope.length_m)
    with Scene(config.simulation) as scene:
        for method in methods:
            replays[method] = replay(trial, method, demo, scene)
            images[method] = snapshot(
                scene.client, target, view="top", width=480, height=480, distance=0.9
            )
    task = TASKS.get(config.task)
    rope = config.simulation.rope
    training = task.training_state.nodes(rope.length_m, rope.segments)
    test = next(iter(replays.values())).observed[0].nodes
    fixtures = (task.fixtures(training, config.simulation), task.fixtures(test, config.simulation))
    return [
        trial_frames(name, demo, replays, figures / "trial.png", fixtures, why),
        tangent_graphs(name, demo, replays, figures / "tangent_graphs.png"),
        final_renders(name, images, replays, figures / "final_shapes.png"),
    ]


def trial_frames(
    name: str,
    demo: Demonstration,
    replays: dict,
    path: Path,
    fixtures: tuple[tuple[Cylinder, ...], tuple[Cylinder, ...]] = ((), ()),
    why: str = "",
):
    """The training and each method's trial frame by frame, with the task's fixtures
    (`fixtures`: the training scene's and the trial's), on shared axes fitted to what is
    drawn. `name` names the trial ("State 1111"), `why` says why it is shown."""
    panels = 1 + len(replays)
    drawn = [demo.nodes.reshape(-1, demo.nodes.shape[-1]), demo.tcp_positions, demo.final_nodes]
    for run in replays.values():
        execution = run.execution
        drawn += [execution.frame_nodes.reshape(-1, execution.frame_nodes.shape[-1])]
        drawn += [execution.final_nodes, run.plan.motions[0].waypoints]
        drawn += [run.observed[0].observation.points]
    for fixture in (*fixtures[0], *fixtures[1]):
        centre, radius = np.array([fixture.x_m, fixture.y_m]), fixture.radius_m
        drawn += [np.stack([centre - radius, centre + radius])]
    points = np.concatenate([np.asarray(p)[:, :2] for p in drawn])
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.05 * max(float(np.max(high - low)), 0.05)
    low, high = low - pad, high + pad
    width = 4.2  # inches per panel; the height follows the data's aspect
    height = width * (high[1] - low[1]) / (high[0] - low[0])
    fig, axes = plt.subplots(
        1,
        panels,
        figsize=(width * panels, min(height, 2 * width) + 1.1),
        sharex=True,
        sharey=True,
        constrained_layout=True,
    )
    for ax, shown in zip(axes, [fixtures[0]] + [fixtures[1]] * len(replays), strict=True):
        for fixture in shown:
            ax.add_patch(plt.Circle((fixture.x_m, fixture.y_m), fixture.radius_m, color="tab:blue"))
    _draw_frames(axes[0], demo.nodes, demo.tcp_positions, demo.final_nodes)
    axes[0].set_title("Training (demonstration)", fontsize=10)
    for ax, (method, run) in zip(axes[1:], replays.items(), strict=True):
        execution, row = run.execution, run.row
        waypoints = run.plan.motions[0].waypoints
        _draw_frames(ax, execution.frame_nodes, waypoints, execution.final_nodes)
        ax.plot(*run.observed[0].observation.points[:, :2].T, "k:", lw=1, label="observed rope")
        if row.severed:
            where = waypoints[min(row.severed_frame, len(waypoints) - 1), :2]
            ax.plot(*where, "kX", ms=12, label=f"severed (towards waypoint {row.severed_frame})")
        ax.set_title(
            f"{method_label(method)}: largest gripper distance "
            f"{100 * row.max_gripper_distance_m:.1f} cm"
            + ("\nthe rope severed" if row.severed else "\nthe rope held"),
            fontsize=10,
        )
    for ax in axes:
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[1].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{name}: the rope at the frames (red, darker later), the gripper's waypoints (green)"
    )
    labels = [method_label(method) for method in replays]
    caption = (
        f"{name}, the trial {why or 'shown'}: the training and "
        f"{_and_names(labels)} on the same rope; shared axes, world frame; X marks where the "
        "rope severed."
    )
    return _save(fig, path, tight=True), caption


def _draw_frames(ax, frames: np.ndarray, gripper: np.ndarray, final: np.ndarray) -> None:
    for k, nodes in enumerate(frames):
        ax.plot(
            nodes[:, 0],
            nodes[:, 1],
            color="red",
            alpha=0.25 + 0.75 * k / max(len(frames) - 1, 1),
            lw=1.5,
        )
    ax.plot(final[:, 0], final[:, 1], color="darkred", lw=2.5, label="final rope")
    ax.plot(gripper[:, 0], gripper[:, 1], "g.-", lw=1.5, label="gripper waypoints")


def tangent_graphs(name: str, demo: Demonstration, replays: dict, path: Path):
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6), sharey=True, constrained_layout=True)
    first = next(iter(replays.values()))
    heading = float(first.row.theta0_deg)
    curves = {
        "training": (demo.nodes[0, :, :2], 0.0),
        f"test ({name[0].lower()}{name[1:]})": (first.observed[0].observation.points, heading),
    }
    for label, (curve, offset) in curves.items():
        arc, angle = _tangent_graph(curve)
        left.plot(arc, angle - offset, marker="o", ms=3, label=label)
    _style(
        left,
        "Tangent graphs at the start (Fig. 4)",
        r"arc length $s / L$",
        r"tangent direction $-\ \theta_0$ (deg)",
    )
    left.legend()
    right.plot(*_tangent_graph(demo.final_nodes[:, :2]), marker="o", ms=3, label="training")
    for method, run in replays.items():
        arc, angle = _tangent_graph(run.execution.final_nodes[:, :2])
        right.plot(arc, angle - heading, marker="o", ms=3, label=method_label(method))
    _style(right, "Tangent graphs of the final shapes", r"arc length $s / L$", "")
    right.legend()
    caption = "Tangent direction against arc length, relative to the root's heading."
    return _save(fig, path), caption


def final_renders(name: str, images: dict, replays: dict, path: Path):
    fig, axes = plt.subplots(
        1, len(images), figsize=(4.2 * len(images), 4.6), constrained_layout=True
    )
    for ax, (method, image) in zip(np.atleast_1d(axes), images.items(), strict=True):
        ax.imshow(image)
        ax.set_axis_off()
        row = replays[method].row
        ax.set_title(
            f"{method_label(method)}: "
            + ("severed" if row.severed else "held")
            + f", distortion {1e5 * row.distortion_m2:.2f}e-5 m$^2$",
            fontsize=10,
        )
    fig.suptitle(f"{name}: the final rope from above, the same view for every method")
    caption = "The simulated scene at the end of each trial, rendered from above with one camera."
    return _save(fig, path), caption


def _tangent_graph(curve: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    steps = np.diff(curve, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    arc = (np.cumsum(lengths) - lengths / 2) / lengths.sum()
    return arc, np.degrees(np.unwrap(np.arctan2(steps[:, 1], steps[:, 0])))


def _style(ax, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _save(fig, path: Path, tight: bool = False) -> Path:
    """Save `fig` at 110 dpi (`tight`: cropped to what is drawn, with a small pad)."""
    if tight:
        fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.08)
    else:
        fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def camera_trial(
    trials: pd.DataFrame, config: BenchConfig, demo: Demonstration, figures: Path
) -> list:
    """A camera trial seen and planned: its depth image, the cloud with the true rope, the
    rope traced in it, and each method's planned gripper path. The trial is `showcase`'s
    among the rows a camera (not the nodes) observed, with depth noise where some had it."""
    from tsmrpm_bench.methods import make_plans
    from tsmrpm_bench.sim import camera as sim_camera
    from tsmrpm_bench.trial import first_observation

    seen = trials[trials["camera"].astype(str) != "nodes"]
    noisy = seen["depth_noise"].astype(str) == "True"  # read as text or as a boolean
    if noisy.any():
        seen = seen[noisy]
    shown = showcase(seen)
    if shown is None:
        return []
    trial = config.trial(shown.trial_id)
    rope = trial.simulation.rope
    nodes = trial.state.nodes(rope.length_m, rope.segments)
    model = trial.observation
    with Scene(trial.simulation) as scene:
        observed = first_observation(trial, nodes, scene)
        image = sim_camera.render(scene.client, model.pose(trial.state.root_pose))
    observation = observed.observation
    plans = make_plans(trial.methods, demo, 0, observation)
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.4), constrained_layout=True)
    shown_depth = np.where(image.depth_m < sim_camera.FAR_M * 0.99, image.depth_m, np.nan)
    picture = axes[0].imshow(shown_depth, cmap="viridis")
    fig.colorbar(picture, ax=axes[0], shrink=0.8, label="depth (m)")
    axes[0].contour(image.body == scene.rope.body, levels=[0.5], colors="red", linewidths=0.6)
    axes[0].set_title(f"{model.camera} camera: depth, the rope outlined")
    axes[0].set_axis_off()
    cloud = observation.points[1:]
    for ax in axes[1:]:
        ax.plot(cloud[:, 0], cloud[:, 1], ".", color="0.6", ms=2, label="cloud")
        ax.plot(*nodes[0, :2], "ks", ms=6, label="root (known)")
    axes[1].plot(nodes[:, 0], nodes[:, 1], "k-", lw=1, label="true rope")
    _style(axes[1], f"the cloud ({len(cloud)} points)", "x (m)", "y (m)")
    if observation.rope is not None:
        axes[2].plot(*observation.rope[:, :2].T, "o-", color="tab:blue", ms=3, label="traced")
    axes[2].plot(nodes[:, 0], nodes[:, 1], "k--", lw=1, label="true rope")
    distance = observed.measured.get("trace_distance_m")
    traced = "not traced" if distance is None else f"{1e3 * distance:.1f} mm from the truth"
    _style(axes[2], f"the traced rope ({traced})", "x (m)", "")
    for k, (name, planned) in enumerate(plans.items()):
        if planned.plan is None:
            continue
        waypoints = planned.plan.motions[0].waypoints
        axes[3].plot(*waypoints[:, :2].T, "-", color=f"C{k}", label=method_label(name))
    circle = plt.Circle(nodes[0, :2], rope.length_m, fill=False, ls=":", color="0.3")
    axes[3].add_patch(circle)
    _style(axes[3], "the planned gripper paths", "x (m)", "")
    for ax in axes[1:]:
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7, loc="best")
    path = _save(fig, figures / "camera_trial.png")
    setting = trials.loc[trials["trial_id"] == shown.trial_id, "setting"].iloc[0]
    caption = (
        f"Trial {shown.trial_id} ({setting}), {shown.why}: what the camera saw (its depth, "
        "the rope's pixels outlined), the cloud the methods got, the rope traced in it from the "
        "root with the known length, and each method's planned path of the free gripper (the "
        "dotted circle: the rope's length around its held root)."
    )
    return [(path, caption)]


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


def steps_figure(
    trial_id: int,
    methods: list[str],
    config: BenchConfig,
    demo: Demonstration,
    path: Path,
    why: str = "",
) -> tuple[Path, str]:
    """The rope in 3D after each step, in its root's frame: the demonstration on the training
    rope (top row), then the trial replayed with each method (a row each), the crossings seen
    from above marked, the free gripper's path of the step drawn."""
    from tsmrpm_bench.tasks import to_root_frame

    trial = config.trial(trial_id)
    with Scene(config.simulation) as scene:
        replays = {method: replay(trial, method, demo, scene) for method in methods}
    steps = len(demo.steps)
    rows = [("demonstration", [(s.final_nodes, s.tcp_positions[0]) for s in demo.steps])]
    for method, outcome in replays.items():
        records = outcome.execution.step_records if outcome.execution is not None else ()
        framed = [
            (
                to_root_frame(record.final_nodes, trial.state.root_pose),
                to_root_frame(record.tcp_positions[0], trial.state.root_pose)
                if record.tcp_positions.size
                else np.empty((0, 3)),
            )
            for record in records
        ]
        rows.append((method_label(method), framed))
    fig = plt.figure(figsize=(3.6 * steps, 2.9 * len(rows)))
    every = np.concatenate([points for _, row in rows for pair in row for points in pair])
    low, high = every.min(axis=0), every.max(axis=0)
    for r, (label, row) in enumerate(rows):
        for s in range(steps):
            ax = fig.add_subplot(len(rows), steps, r * steps + s + 1, projection="3d")
            if s < len(row):
                nodes, path_of_tcp = row[s]
                ax.plot(*nodes.T, "-o", color="C3", ms=2, lw=1.5)
                ax.plot(*nodes[0], "ks", ms=4)
                if len(path_of_tcp):
                    ax.plot(*path_of_tcp.T, ":", color="C0", lw=1)
                for near, _, _ in crossings_from_above(nodes):
                    point = _at(nodes, near)
                    ax.plot([point[0]] * 2, [point[1]] * 2, [0, point[2]], color="k", lw=0.8)
            else:
                ax.text2D(0.3, 0.5, "not performed", transform=ax.transAxes, fontsize=8)
            ax.set_xlim(low[0], high[0])
            ax.set_ylim(low[1], high[1])
            ax.set_zlim(0, high[2])
            ax.set_box_aspect((high[0] - low[0], high[1] - low[1], high[2]))
            ax.view_init(elev=35, azim=-60)
            ax.tick_params(labelsize=6)
            ax.set_title(f"{label}: after step {s + 1}", fontsize=8)
    fig.suptitle(f"Trial {trial_id}, {why}" if why else f"Trial {trial_id}", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.25 / len(rows)))
    caption = (
        f"Trial {trial_id} ({why}): the rope after each step in its root's frame, the "
        "demonstration on the training rope first; dotted, the free gripper's path; black "
        "lines drop from each crossing seen from above."
    )
    return _save(fig, path), caption


def _at(nodes: np.ndarray, s: float) -> np.ndarray:
    """The point at `s` segments along the polyline `nodes`."""
    k = min(int(s), len(nodes) - 2)
    return nodes[k] + (s - k) * (nodes[k + 1] - nodes[k])
