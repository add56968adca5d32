"""The report's figures that replay a trial through the sweep's trial path, in the simulator:
a trial's frames, tangent graphs and final renders (the paper's showcase), and a task's trial
step by step. A plug-in asks for them in its `report_figures`. They need PyBullet; the
report leaves them out, and says so, where it is not installed.

Each function returns ``(path, caption)``; the captions go into report.md.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import Demonstration
from tsmrpm_bench.engines import open_scene
from tsmrpm_bench.methods import method_label
from tsmrpm_bench.report.plots import and_names, save, style_axes
from tsmrpm_bench.sim.camera import root_view_target
from tsmrpm_bench.sim.records import Cylinder
from tsmrpm_bench.tasks import crossings_from_above
from tsmrpm_bench.trial import replay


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
    with open_scene(config.simulation) as scene:
        for method in methods:
            replays[method] = replay(trial, method, demo, scene)
            images[method] = scene.snapshot(target, view="top", width=480, height=480, distance=0.9)
    task = config.task_object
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
        f"{and_names(labels)} on the same rope; shared axes, world frame; X marks where the "
        "rope severed."
    )
    return save(fig, path, tight=True), caption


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
    style_axes(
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
    style_axes(right, "Tangent graphs of the final shapes", r"arc length $s / L$", "")
    right.legend()
    caption = "Tangent direction against arc length, relative to the root's heading."
    return save(fig, path), caption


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
    return save(fig, path), caption


def _tangent_graph(curve: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    steps = np.diff(curve, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    arc = (np.cumsum(lengths) - lengths / 2) / lengths.sum()
    return arc, np.degrees(np.unwrap(np.arctan2(steps[:, 1], steps[:, 0])))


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
    with open_scene(config.simulation) as scene:
        replays = {method: replay(trial, method, demo, scene) for method in methods}
    steps = len(demo.steps)
    demonstrated = [
        (s.final_nodes, s.tcp_positions[0] if len(s.tcp_positions) else np.empty((0, 3)))
        for s in demo.steps
    ]  # a step without a motion (one that only lets go) draws no path
    rows = [("demonstration", demonstrated)]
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
    return save(fig, path), caption


def _at(nodes: np.ndarray, s: float) -> np.ndarray:
    """The point at `s` segments along the polyline `nodes`."""
    k = min(int(s), len(nodes) - 2)
    return nodes[k] + (s - k) * (nodes[k + 1] - nodes[k])
