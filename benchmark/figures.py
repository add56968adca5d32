"""The report's figures: pure functions of the rows (matplotlib, Agg), and the figures of one
showcase trial, replayed through the sweep's trial path.

Each function returns ``(path, caption)``; the captions go into report.md.
"""

from __future__ import annotations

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
from tsmrpm_bench.tasks import TASKS  # noqa: E402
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
STATE_COLUMNS = tuple(column.name for column in ROPE_STATE_COLUMNS)


def row_figures(trials: pd.DataFrame, rope_length_m: float, figures: Path) -> list:
    """The figures drawn from the rows alone (and, for rows of several observation settings,
    the rates against them)."""
    drawn = [
        by_parameter(trials, figures / "by_parameter.png"),
        distributions(trials, figures / "distributions.png"),
        gripper_distance(trials, rope_length_m, figures / "gripper_distance.png"),
    ]
    if _observation_settings(trials) > 1:
        drawn.append(by_observation(trials, figures / "by_observation.png"))
    return drawn


def _observation_settings(trials: pd.DataFrame) -> int:
    if not {"noise_std_m", "drop_fraction"} <= set(trials):
        return 1
    return len(trials[["noise_std_m", "drop_fraction"]].drop_duplicates())


def by_observation(trials: pd.DataFrame, path: Path):
    """Overstretch rate (Wilson intervals) and median distortion (IQR band) against the noise,
    per method, a column per drop fraction."""
    drops = sorted(trials["drop_fraction"].unique())
    fig, axes = plt.subplots(
        2, len(drops), figsize=(6.5 * len(drops), 8), sharey="row", squeeze=False,
        constrained_layout=True,
    )  # fmt: skip
    for drop, (top, bottom) in zip(drops, axes.T, strict=True):
        for method, group in _methods(trials[trials["drop_fraction"] == drop]):
            by = group.groupby("noise_std_m")
            counts = by["overstretched"].agg(lambda s: int(s.fillna(False).sum()))
            sizes = by.size()
            bounds = np.array([wilson_interval(c, n) for c, n in zip(counts, sizes, strict=True)])
            noise_mm = 1e3 * counts.index.to_numpy()
            rate = 100 * counts / sizes
            top.errorbar(
                noise_mm, rate, yerr=[rate - 100 * bounds[:, 0], 100 * bounds[:, 1] - rate],
                marker="o", capsize=3, label=method_label(method),
            )  # fmt: skip
            ok = group[group["status"] == "ok"].groupby("noise_std_m")["distortion_m2"]
            if len(ok):
                median, q1, q3 = (1e5 * ok.quantile(q) for q in (0.5, 0.25, 0.75))
                bottom.plot(1e3 * median.index, median, marker="o", label=method_label(method))
                bottom.fill_between(1e3 * median.index, q1, q3, alpha=0.2)
        _style(top, f"{100 * drop:.0f}% of points dropped", "noise sd (mm)", "overstretched (%)")
        _style(bottom, "", "noise sd (mm)", r"distortion ($10^{-5}$ m$^2$), ok trials")
        bottom.set_yscale("log")
    for panel in (axes[0, 0], axes[1, 0]):
        if panel.get_legend_handles_labels()[0]:
            panel.legend()
    caption = (
        "Overstretch rate with 95% Wilson intervals (top) and median distortion of the trials "
        "that ran ok with its interquartile band (bottom) against the observation's Gaussian "
        "noise, per method, one column per fraction of dropped points. Every setting of a "
        "state sees the same random draws, scaled."
    )
    return _save(fig, path), caption


def _methods(trials: pd.DataFrame):
    return trials.groupby("method", sort=False)


def by_parameter(trials: pd.DataFrame, path: Path):
    fig, axes = plt.subplots(
        2, len(STATE_COLUMNS), figsize=(19, 7.5), sharey="row", constrained_layout=True
    )
    for column, (top, bottom) in zip(STATE_COLUMNS, axes.T, strict=True):
        for method, group in _methods(trials):
            by = group.groupby(column)
            counts = by["overstretched"].agg(lambda s: int(s.fillna(False).sum()))
            sizes = by.size()
            bounds = np.array([wilson_interval(c, n) for c, n in zip(counts, sizes, strict=True)])
            rate = 100 * counts / sizes
            top.errorbar(
                rate.index,
                rate,
                yerr=np.clip([rate - 100 * bounds[:, 0], 100 * bounds[:, 1] - rate], 0, None),
                marker="o",
                capsize=3,
                label=method_label(method),
            )
            ok = group[group["status"] == "ok"]
            quartiles = 1e5 * ok.groupby(column)["distortion_m2"].quantile([0.25, 0.5, 0.75])
            quartiles = quartiles.unstack()
            if len(quartiles):
                bottom.plot(quartiles.index, quartiles[0.5], marker="o", label=method_label(method))
                bottom.fill_between(quartiles.index, quartiles[0.25], quartiles[0.75], alpha=0.2)
        n_text = f"n = {int(sizes.min())}" + (
            f"..{int(sizes.max())}" if sizes.max() != sizes.min() else ""
        )
        flat = (
            "\n(flat: the arms' fixture moves with the root)" if column in ROOT_POSE_COLUMNS else ""
        )
        _style(top, f"{n_text} trials per point{flat}", STATE_LABELS[column], "overstretched (%)")
        _style(bottom, "", STATE_LABELS[column], r"distortion ($10^{-5}$ m$^2$)")
        bottom.set_yscale("log")
    for panel in (axes[0, 0], axes[1, 0]):
        if panel.get_legend_handles_labels()[0]:  # no distortion line when no trial ran ok
            panel.legend()
    fig.suptitle(
        "Overstretch rate (95% Wilson intervals) and median distortion (band: IQR) by each "
        "state parameter"
    )
    caption = (
        "Overstretch rate with 95% Wilson intervals (top) and median distortion with its "
        "interquartile band (bottom) per value of each state parameter. P0 and theta0 are "
        "flat because the arms stand on a fixture that moves with the root: only the rope's "
        "shape (L0, theta_c) changes a plan relative to the root."
    )
    return _save(fig, path), caption


def distributions(trials: pd.DataFrame, path: Path):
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
            for method, group in _methods(ok):
                ax.hist(
                    1e5 * group[column][group[column] > 0],
                    bins=1e5 * bins,
                    alpha=0.6,
                    label=f"{method_label(method)} (n = {int((group[column] > 0).sum())})",
                )
            ax.set_xscale("log")
            ax.legend()
        _style(
            ax, f"Shape distortion: {title}", r"distortion ($10^{-5}$ m$^2$, log scale)", "trials"
        )
    shared = trials.groupby("trial_id")["registration_s"].min().dropna()
    names = " and ".join(method_label(m) for m in dict.fromkeys(trials["method"]))
    axes[1, 0].hist(1e3 * shared, bins=50, color="gray")
    _style(
        axes[1, 0], f"Registration time per state, shared by {names}", "registration (ms)", "states"
    )
    excess = trials["registration_s"] - trials.groupby("trial_id")["registration_s"].transform(
        "min"
    )
    for method, group in _methods(trials.assign(excess_ms=1e3 * excess)):
        axes[1, 1].hist(group["excess_ms"].dropna(), bins=50, alpha=0.6, label=method_label(method))
    axes[1, 1].legend()
    _style(
        axes[1, 1],
        "What differs: each method's time above the state's fastest",
        "registration + transfer - the state's fastest (ms)",
        "trials",
    )
    caption = (
        f"Top: distortion per trial, with the run's registration settings and with the paper's "
        f"plain algorithm. Bottom: the methods share one registration per state, so its time is "
        f"one distribution (left, the state's fastest method: the registration plus the "
        f"smallest transfer); what differs between {names} is their transfer (right)."
    )
    return _save(fig, path), caption


def gripper_distance(trials: pd.DataFrame, rope_length_m: float, path: Path):
    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    for method, group in _methods(trials):
        values = np.sort(group["max_gripper_distance_m"].dropna().to_numpy())
        if len(values):
            ax.step(
                100 * values,
                np.arange(1, len(values) + 1) / len(values),
                where="post",
                label=f"{method_label(method)} (n = {len(values)})",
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
    )
    return _save(fig, path), caption


def showcase_trial(trials: pd.DataFrame, method: str = "tps-rpm") -> int | None:
    """The typical failure: a state every method ran ok in which `method` (else the first
    method that ever overstretched) overstretched and severed the rope, the one whose largest
    gripper distance is nearest the median of its overstretched trials; else an overstretched
    one; where no plan overstretched, the same among the severed ones; else the first state
    every method ran ok; None if there is none."""
    ok = trials.groupby("trial_id")["status"].agg(lambda s: bool((s == "ok").all()))
    candidates = set(ok[ok].index)
    if not candidates:
        return None
    stretched = trials[trials["overstretched"].fillna(False).astype(bool)]
    if stretched.empty:  # no plan overstretched: the failure is a rope that severed anyway
        stretched = trials[trials["severed"].fillna(False).astype(bool)]
    if method not in set(stretched["method"]) and len(stretched):
        method = stretched["method"].iloc[0]
    stretched = stretched[(stretched["method"] == method) & stretched["trial_id"].isin(candidates)]
    if stretched.empty:
        return int(min(candidates))
    median = stretched["max_gripper_distance_m"].median()
    severed = stretched[stretched["severed"].fillna(False).astype(bool)]
    pool = severed if len(severed) else stretched
    nearest = (pool["max_gripper_distance_m"] - median).abs().sort_values(kind="stable")
    return int(pool.loc[nearest.index[0], "trial_id"])


def trial_figures(
    trial_id: int, methods: list[str], config: BenchConfig, demo: Demonstration, figures: Path
) -> list:
    """Replay the trial with each method; its frames, tangent graphs and final renders."""
    replays, images = {}, {}
    trial = config.trial(trial_id)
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
        trial_frames(trial_id, demo, replays, figures / "trial.png", fixtures),
        tangent_graphs(trial_id, demo, replays, figures / "tangent_graphs.png"),
        final_renders(trial_id, images, replays, figures / "final_shapes.png"),
    ]


def trial_frames(
    trial_id: int,
    demo: Demonstration,
    replays: dict,
    path: Path,
    fixtures: tuple[tuple[Cylinder, ...], tuple[Cylinder, ...]] = ((), ()),
):
    """The training and each method's trial frame by frame, with the task's fixtures
    (`fixtures`: the training scene's and the trial's)."""
    panels = 1 + len(replays)
    fig, axes = plt.subplots(
        1, panels, figsize=(5 * panels, 5.4), sharex=True, sharey=True, constrained_layout=True
    )
    for ax, shown in zip(axes, [fixtures[0]] + [fixtures[1]] * len(replays), strict=True):
        for fixture in shown:
            ax.add_patch(plt.Circle((fixture.x_m, fixture.y_m), fixture.radius_m, color="tab:blue"))
    _draw_frames(axes[0], demo.nodes, demo.tcp_positions, demo.final_nodes)
    axes[0].set_title("Training (demonstration)")
    for ax, (method, run) in zip(axes[1:], replays.items(), strict=True):
        execution, row = run.execution, run.row
        waypoints = run.plan.motions[0].waypoints
        _draw_frames(ax, execution.frame_nodes, waypoints, execution.final_nodes)
        ax.plot(*run.observed[0].observation.points.T, "k:", lw=1, label="observed rope")
        if row.severed:
            where = waypoints[min(row.severed_frame, len(waypoints) - 1), :2]
            ax.plot(*where, "kX", ms=12, label=f"severed (towards waypoint {row.severed_frame})")
        ax.set_title(
            f"{method_label(method)}: largest gripper distance "
            f"{100 * row.max_gripper_distance_m:.1f} cm"
            + ("\nthe rope severed" if row.severed else "\nthe rope held")
        )
    for ax in axes:
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[1].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"State {trial_id}: the rope at the frames (red, darker later), the gripper's "
        "waypoints (green)"
    )
    caption = (
        f"State {trial_id}, the typical failure: a TPS-RPM plan whose largest gripper distance is "
        "near the median of the overstretched TPS-RPM trials, beside TSM-RPM's on the same rope; "
        "shared axes, world frame; X marks where the rope severed."
    )
    return _save(fig, path), caption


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


def tangent_graphs(trial_id: int, demo: Demonstration, replays: dict, path: Path):
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6), sharey=True, constrained_layout=True)
    first = next(iter(replays.values()))
    heading = float(first.row.theta0_deg)
    curves = {
        "training": (demo.nodes[0, :, :2], 0.0),
        f"test (state {trial_id})": (first.observed[0].observation.points, heading),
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


def final_renders(trial_id: int, images: dict, replays: dict, path: Path):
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
    fig.suptitle(f"State {trial_id}: the final rope from above, the same view for every method")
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


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
