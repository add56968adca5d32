"""Reports of a finished run: Table I beside the paper's, figures, and report.md.

`write_report(OUT)` reads `OUT/trials.csv` (and `OUT/run.json` and `OUT/demos/` for the
figures that replay a trial) and writes `table1.md`, `table1.csv`, `figures/*.png` and
`report.md` into OUT.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from tsmrpm_bench.config import BenchConfig  # noqa: E402
from tsmrpm_bench.demonstration import Demonstration  # noqa: E402
from tsmrpm_bench.methods import METHODS  # noqa: E402
from tsmrpm_bench.plugins import PluginError, load_plugins  # noqa: E402
from tsmrpm_bench.sim.render import save_snapshot, snapshot  # noqa: E402
from tsmrpm_bench.sim.rope import RopeConfig  # noqa: E402
from tsmrpm_bench.sim.scene import Scene  # noqa: E402
from tsmrpm_bench.trial import STATE_COLUMNS, replay  # noqa: E402

# Table I of the paper: 7350 trials per method; distortion in units of 1e-5.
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
STATE_LABELS = {
    "p0_x_m": "P0 x (m)",
    "p0_y_m": "P0 y (m)",
    "theta0_deg": "theta0 (deg)",
    "l0_m": "L0 (m)",
    "theta_c_deg": "theta_c (deg)",
}


class ReportError(ValueError):
    """A run folder that cannot be reported on."""


def load_trials(out: Path) -> pd.DataFrame:
    path = Path(out) / "trials.csv"
    if not path.exists():
        raise ReportError(
            f"{path} does not exist: run `tsmrpm-bench run --out {out}` first (or point "
            "`report` at a folder that holds a run)."
        )
    trials = pd.read_csv(path, keep_default_na=True)
    if trials.empty:
        raise ReportError(f"{path} holds no trials.")
    return trials


def table1(trials: pd.DataFrame, with_paper: bool = True) -> pd.DataFrame:
    """Per method: n, mean and std of registration time (ms) and distortion, overstretched and
    severed counts, trials per status; then the paper's rows if `with_paper`."""
    statuses = sorted(set(trials["status"]) | {"ok"})
    rows = []
    for method, group in trials.groupby("method", sort=False):
        ok = group[group["status"] == "ok"]
        row = {
            "method": method,
            "source": "this run",
            "n": len(group),
            "registration_ms_mean": 1e3 * group["registration_s"].mean(),
            "registration_ms_std": 1e3 * group["registration_s"].std(),
            "distortion_mean": ok["distortion"].mean(),
            "distortion_std": ok["distortion"].std(),
            "overstretched": int(group["overstretched"].sum()),
            "severed": int(group["severed"].sum()),
        }
        row.update({f"status_{s}": int((group["status"] == s).sum()) for s in statuses})
        rows.append(row)
    for method, paper in PAPER_TABLE.items() if with_paper else ():
        rows.append(
            {
                "method": method,
                "source": "paper",
                "n": PAPER_TRIALS,
                "registration_ms_mean": round(1e3 * paper["registration_s"][0], 9),
                "registration_ms_std": round(1e3 * paper["registration_s"][1], 9),
                "distortion_mean": paper["distortion"][0],
                "distortion_std": paper["distortion"][1],
                "overstretched": paper["overstretched"],
            }
        )
    table = pd.DataFrame(rows)
    for column in ["n", "overstretched", "severed", *[c for c in table if c.startswith("status_")]]:
        table[column] = table[column].astype("Int64")
    return table


def table1_markdown(table: pd.DataFrame) -> str:
    status_columns = [c for c in table if c.startswith("status_")]
    header = [
        "method",
        "source",
        "n",
        "registration time (ms)",
        "shape distortion (1e-5)",
        "overstretched",
        "severed",
    ] + [c.removeprefix("status_") for c in status_columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in table.iterrows():
        cells = [
            row["method"],
            row["source"],
            _integer(row["n"]),
            f"{row['registration_ms_mean']:.1f} ± {row['registration_ms_std']:.1f}",
            f"{1e5 * row['distortion_mean']:.3f} ± {1e5 * row['distortion_std']:.3f}",
            _integer(row["overstretched"]),
            _integer(row["severed"]),
            *(_integer(row[c]) for c in status_columns),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_lines(trials: pd.DataFrame) -> list[str]:
    lines = []
    for method, group in trials.groupby("method", sort=False):
        ok = int((group["status"] == "ok").sum())
        failed = {s: int(n) for s, n in group["status"].value_counts().items() if s != "ok"}
        failures = ", ".join(f"{n} {s}" for s, n in failed.items()) or "none failed"
        lines.append(
            f"{method}: {int(group['overstretched'].sum())} of {len(group)} trials overstretched "
            f"the rope, {int(group['severed'].sum())} severed it; {ok} ran ok ({failures}); "
            f"median distortion {group['distortion'].median():.3g}, median registration "
            f"{1e3 * group['registration_s'].median():.0f} ms."
        )
    return lines


def write_report(out: Path) -> list[Path]:
    """Write every report file into `out`; returns the paths written."""
    out = Path(out)
    trials = load_trials(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    config, demo = _run_config(out)
    rope_length_m = (config.simulation.rope if config else RopeConfig()).length_m
    with_paper = config is None or config.task == "straighten"
    table = table1(trials, with_paper)
    table.to_csv(out / "table1.csv", index=False)
    markdown = table1_markdown(table)
    (out / "table1.md").write_text(markdown)
    written = [out / "table1.csv", out / "table1.md"]
    written += [
        _by_parameter(trials, figures / "by_parameter.png"),
        _distributions(trials, figures / "distributions.png"),
        _gripper_distance(trials, rope_length_m, figures / "gripper_distance.png"),
    ]
    notes = []
    showcase = showcase_trial(trials)
    if config is None or demo is None:
        notes.append(
            "The trial figures need the run's run.json and demos/; this folder lacks them."
        )
    elif showcase is None:
        notes.append("No trial ran ok with every method, so no trial is shown.")
    elif unknown := sorted(set(trials["method"]) - set(METHODS.names())):
        notes.append(f"No trial is replayed: methods {', '.join(unknown)} are not registered.")
    else:
        written += _trial_figures(
            showcase, list(dict.fromkeys(trials["method"])), config, demo, figures
        )
    if not with_paper:
        notes.append(f"The paper's Table I is for the straighten task, not {config.task}.")
    report = ["# Benchmark report", ""]
    report += [f"- {line}" for line in summary_lines(trials)] + [""]
    report += ["## Table I", "", markdown]
    report += [f"_{note}_\n" for note in notes]
    report += ["## Figures", ""]
    for path in written[2:]:
        report += [f"![{path.stem}](figures/{path.name})", ""]
    (out / "report.md").write_text("\n".join(report))
    return [*written, out / "report.md"]


def _run_config(out: Path) -> tuple[BenchConfig | None, Demonstration | None]:
    run = out / "run.json"
    if not run.exists():
        return None, None
    config = BenchConfig.from_dict(json.loads(run.read_text())["config"])
    try:
        load_plugins(config.plugins)
    except PluginError as error:
        raise ReportError(f"{run}: the run's plug-ins cannot be loaded: {error}") from None
    demo_path = out / "demos" / f"{config.task}.npz"
    if not demo_path.exists():
        return config, None
    return config, Demonstration.load(demo_path)[0]


def showcase_trial(trials: pd.DataFrame) -> int | None:
    """A trial that every method ran ok and some method overstretched (the middle one of
    those), else the first that every method ran ok; None if there is none."""
    ok = trials.groupby("trial_id")["status"].apply(lambda s: bool((s == "ok").all()))
    candidates = list(ok[ok].index)
    if not candidates:
        return None
    stretched = set(trials.loc[trials["overstretched"] == 1, "trial_id"])
    both = [t for t in candidates if t in stretched]
    return int(both[len(both) // 2] if both else candidates[0])


def _style(ax, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _by_parameter(trials: pd.DataFrame, path: Path) -> Path:
    fig, axes = plt.subplots(2, len(STATE_COLUMNS), figsize=(18, 7), constrained_layout=True)
    for column, (top, bottom) in zip(STATE_COLUMNS, axes.T, strict=True):
        for method, group in trials.groupby("method", sort=False):
            by = group.groupby(column)
            top.plot(by["overstretched"].mean() * 100, marker="o", label=method)
            bottom.plot(by["distortion"].median(), marker="o", label=method)
        _style(top, f"Overstretch rate by {STATE_LABELS[column]}", STATE_LABELS[column], "%")
        _style(
            bottom,
            f"Median distortion by {STATE_LABELS[column]}",
            STATE_LABELS[column],
            "distortion (objective of Eq. 1)",
        )
        bottom.set_yscale("log")
    axes[0, 0].legend()
    fig.suptitle("TPS-RPM vs TSM-RPM across the initial states")
    return _save(fig, path)


def _distributions(trials: pd.DataFrame, path: Path) -> Path:
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    positive = trials["distortion"][trials["distortion"] > 0]
    if len(positive):
        bins = np.logspace(np.log10(positive.min()), np.log10(positive.max()) + 1e-9, 50)
        for method, group in trials.groupby("method", sort=False):
            values = group["distortion"][group["distortion"] > 0]
            left_out = int((group["distortion"] <= 0).sum())
            label = f"{method} (n={len(values)}" + (
                f", {left_out} <= 0 not shown)" if left_out else ")"
            )
            left.hist(values, bins=bins, alpha=0.6, label=label)
        left.set_xscale("log")
    _style(
        left, "Shape distortion per trial", "distortion (objective of Eq. 1, log scale)", "trials"
    )
    left.legend()
    for method, group in trials.groupby("method", sort=False):
        right.hist(1e3 * group["registration_s"].dropna(), bins=50, alpha=0.6, label=method)
    _style(right, "Registration time per trial", "registration and transfer (ms)", "trials")
    right.legend()
    return _save(fig, path)


def _gripper_distance(trials: pd.DataFrame, rope_length_m: float, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
    for method, group in trials.groupby("method", sort=False):
        ax.scatter(group["trial_id"], group["max_gripper_distance_m"], s=3, alpha=0.5, label=method)
    ax.axhline(rope_length_m, color="k", linestyle="--", label=f"rope length ({rope_length_m} m)")
    _style(ax, "Largest gripper distance along each plan", "trial id", "max gripper distance (m)")
    ax.legend(markerscale=4)
    return _save(fig, path)


def _trial_figures(
    trial_id: int, methods: list[str], config: BenchConfig, demo: Demonstration, figures: Path
) -> list[Path]:
    replays, snapshots = {}, {}
    with Scene(config.simulation) as scene:
        for method in methods:
            replays[method] = replay(trial_id, method, config, demo, scene)
            final = replays[method].execution.final_nodes
            image = snapshot(
                scene.client, tuple(final.mean(axis=0)), width=480, height=360, distance=0.6
            )
            snapshots[method] = save_snapshot(figures / f"final_{method}.png", image)
    return [
        _trial_frames(trial_id, demo, replays, figures / "trial.png"),
        _tangent_graphs(trial_id, demo, replays, figures / "tangent_graphs.png"),
        *snapshots.values(),
    ]


def _trial_frames(trial_id, demo: Demonstration, replays: dict, path: Path) -> Path:
    panels = 1 + len(replays)
    fig, axes = plt.subplots(1, panels, figsize=(5 * panels, 5), constrained_layout=True)
    _draw_frames(axes[0], demo.nodes, demo.tcp_positions, demo.final_nodes)
    axes[0].set_title("Training (demonstration)")
    for ax, (method, run) in zip(axes[1:], replays.items(), strict=True):
        execution = run.execution
        _draw_frames(ax, execution.frame_nodes, run.plan.waypoints, execution.final_nodes)
        ax.plot(*run.observed.observation.points.T, "k:", lw=1, label="observed rope")
        row = run.row
        ax.set_title(
            f"{method}: max gripper distance {row.max_gripper_distance_m:.3f} m"
            + (", severed" if row.severed else "")
        )
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
    axes[1].legend(loc="best", fontsize=8)
    fig.suptitle(f"Trial {trial_id}: the rope (red) at the frames t = 1..K, gripper path (green)")
    return _save(fig, path)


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


def _tangent_graphs(trial_id, demo: Demonstration, replays: dict, path: Path) -> Path:
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    first = next(iter(replays.values()))
    curves = {
        "training": demo.nodes[0, :, :2],
        f"test (trial {trial_id})": first.observed.observation.points,
    }
    for label, curve in curves.items():
        left.plot(*_tangent_graph(curve), marker="o", ms=3, label=label)
    _style(
        left,
        "Tangent graphs at the start (Fig. 4)",
        "arc length / rope length",
        "tangent direction (deg)",
    )
    left.legend()
    right.plot(*_tangent_graph(demo.final_nodes[:, :2]), marker="o", ms=3, label="training")
    heading = float(first.row.theta0_deg)
    for method, run in replays.items():
        arc, angle = _tangent_graph(run.execution.final_nodes[:, :2])
        right.plot(arc, angle - heading, marker="o", ms=3, label=method)
    _style(
        right,
        "Tangent graphs of the final shapes",
        "arc length / rope length",
        "tangent direction relative to the root's heading (deg)",
    )
    right.legend()
    return _save(fig, path)


def _tangent_graph(curve: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    steps = np.diff(curve, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    arc = (np.cumsum(lengths) - lengths / 2) / lengths.sum()
    return arc, np.degrees(np.unwrap(np.arctan2(steps[:, 1], steps[:, 0])))


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _integer(value) -> str:
    return "" if pd.isna(value) else str(int(value))
