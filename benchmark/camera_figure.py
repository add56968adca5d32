"""The camera's figure in the report: a camera trial seen and planned, replayed in the
simulator (it needs the run's engine)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.engines import open_scene
from tsmrpm_bench.methods import make_plans, method_label
from tsmrpm_bench.paper.figures import showcase
from tsmrpm_bench.records import Demonstration
from tsmrpm_bench.report.plots import save, style_axes
from tsmrpm_bench.sim import camera as sim_camera
from tsmrpm_bench.trial import first_observation


def camera_trial(
    trials: pd.DataFrame, config: BenchConfig, demo: Demonstration, figures: Path
) -> list:
    """A camera trial seen and planned: its depth image, the cloud with the true rope, the
    rope traced in it, and each method's planned gripper path. The trial is `showcase`'s
    among the rows a camera (not the nodes) observed, with depth noise where some had it."""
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
    with open_scene(trial.simulation) as scene:
        observed = first_observation(trial, nodes, scene)
        image = scene.camera_image(model.pose(trial.state.root_pose))
    observation = observed.observation
    plans = make_plans(trial.methods, demo, 0, observation)
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.4), constrained_layout=True)
    shown_depth = np.where(image.depth_m < sim_camera.FAR_M * 0.99, image.depth_m, np.nan)
    picture = axes[0].imshow(shown_depth, cmap="viridis")
    fig.colorbar(picture, ax=axes[0], shrink=0.8, label="depth (m)")
    axes[0].contour(image.shows == sim_camera.ROPE, levels=[0.5], colors="red", linewidths=0.6)
    axes[0].set_title(f"{model.camera} camera: depth, the rope outlined")
    axes[0].set_axis_off()
    cloud = observation.points[1:]
    for ax in axes[1:]:
        ax.plot(cloud[:, 0], cloud[:, 1], ".", color="0.6", ms=2, label="cloud")
        ax.plot(*nodes[0, :2], "ks", ms=6, label="root (known)")
    axes[1].plot(nodes[:, 0], nodes[:, 1], "k-", lw=1, label="true rope")
    style_axes(axes[1], f"the cloud ({len(cloud)} points)", "x (m)", "y (m)")
    if observation.rope is not None:
        axes[2].plot(*observation.rope[:, :2].T, "o-", color="tab:blue", ms=3, label="traced")
    axes[2].plot(nodes[:, 0], nodes[:, 1], "k--", lw=1, label="true rope")
    distance = observed.measured.get("trace_distance_m")
    traced = "not traced" if distance is None else f"{1e3 * distance:.1f} mm from the truth"
    style_axes(axes[2], f"the traced rope ({traced})", "x (m)", "")
    for k, (name, planned) in enumerate(plans.items()):
        if planned.plan is None:
            continue
        waypoints = planned.plan.motions[0].waypoints
        axes[3].plot(*waypoints[:, :2].T, "-", color=f"C{k}", label=method_label(name))
    circle = plt.Circle(nodes[0, :2], rope.length_m, fill=False, ls=":", color="0.3")
    axes[3].add_patch(circle)
    style_axes(axes[3], "the planned gripper paths", "x (m)", "")
    for ax in axes[1:]:
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7, loc="best")
    path = save(fig, figures / "camera_trial.png")
    setting = trials.loc[trials["trial_id"] == shown.trial_id, "setting"].iloc[0]
    caption = (
        f"Trial {shown.trial_id} ({setting}), {shown.why}: what the camera saw (its depth, "
        "the rope's pixels outlined), the cloud the methods got, the rope traced in it from the "
        "root with the known length, and each method's planned path of the free gripper (the "
        "dotted circle: the rope's length around its held root)."
    )
    return [(path, caption)]
