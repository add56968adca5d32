"""Replaying trials: in the PyBullet GUI, or headless into an animated GIF or a PNG strip.

Several methods of one state are replayed one after the other and shown side by side, frame
by frame; every frame carries the method, the simulated time, the grippers' distance and,
once it happened, the sever event.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.engines import open_scene
from tsmrpm_bench.records import Demonstration
from tsmrpm_bench.sim.camera import VIEWS, root_view_target
from tsmrpm_bench.trial import TrialOutcome, replay

FRAME_EVERY_S = 0.05  # simulated seconds between rendered frames
STRIP_FRAMES = 6
FRAME_SIZE = (640, 480)  # width, height of one method's frame


@dataclass(frozen=True)
class Frame:
    """One rendered frame and what it shows."""

    image: np.ndarray
    time_s: float
    gripper_distance_m: float


def run_of(run: Path) -> tuple[BenchConfig, Path | None]:
    """The config a run folder's run.json records, and its demonstrations' folder (None where
    it has none); a clear error where `run` is not a run's folder or its config cannot load."""
    from tsmrpm_bench.run_folder import RunFolder

    folder = RunFolder(run)
    config = folder.config()
    return config, folder.demos if folder.demonstration_file(config.task).exists() else None


def gui_unavailable() -> str | None:
    """Why the PyBullet GUI cannot open here (no display), or None if it may."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return (
            "--gui needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set (a "
            "headless machine or an ssh session without X forwarding); use --gif or --png "
            "to render the trial headless instead"
        )
    return None


def show(
    config: BenchConfig,
    demos: Path,
    trial_id: int,
    methods: str | tuple[str, ...],
    gui: bool = False,
    gif: Path | None = None,
    png: Path | None = None,
    view: str = "perspective",
) -> list[TrialOutcome]:
    """Run the trial with each of `methods`; in the GUI at real time, rendering frames for
    `gif` and `png` (the methods side by side) from `view` ("top" or "perspective")."""
    methods = (methods,) if isinstance(methods, str) else tuple(methods)
    if view not in VIEWS:
        raise ValueError(f"Expected `view` in {VIEWS}, got {view!r}.")
    if gui and (reason := gui_unavailable()):
        raise RuntimeError(reason)
    demo = load_or_record(demos, config.task_object, config.demo_frames, config.simulation)
    results, panels = [], []
    for method in methods:
        result, frames = _replay_rendered(
            config, demo, trial_id, method, gui, bool(gif or png), view
        )
        if (gif or png) and not frames:
            raise RuntimeError(f"trial {trial_id} ended before a frame was rendered")
        results.append(result)
        panels.append(_annotated(frames, result))
    if gif:
        _save_gif(_side_by_side(panels), Path(gif), duration_ms=round(1e3 * FRAME_EVERY_S))
    if png:
        _save_strip(panels, Path(png))
    return results


def _replay_rendered(
    config: BenchConfig,
    demo: Demonstration,
    trial_id: int,
    method: str,
    gui: bool,
    render: bool,
    view: str,
) -> tuple[TrialOutcome, list[Frame]]:
    frames: list[Frame] = []
    ticks = [0]
    step_s = config.simulation.time_step_s
    every = max(1, round(FRAME_EVERY_S / step_s))
    trial = config.trial(trial_id)
    target = root_view_target(trial.state.root_pose, config.simulation.rope.length_m)
    distance = 0.9 if view == "top" else 1.2
    with open_scene(config.simulation, gui=gui) as scene:

        def on_tick() -> None:
            ticks[0] += 1
            if gui:
                time.sleep(step_s)
            if render and ticks[0] % every == 0:
                gap = scene.free_arm.tcp_position() - scene.root_arm.tcp_position()
                image = scene.snapshot(target, view, *FRAME_SIZE, distance=distance)
                frames.append(Frame(image, ticks[0] * step_s, float(np.linalg.norm(gap[:2]))))

        result = replay(trial, method, demo, scene, on_tick=on_tick)
    return result, frames


def _annotated(frames: list[Frame], result: TrialOutcome) -> list[np.ndarray]:
    row = result.row
    sever_s = getattr(result.execution, "severed_time_s", None) if row.severed else None
    images = []
    for frame in frames:
        image = Image.fromarray(frame.image)
        draw = ImageDraw.Draw(image)
        lines = [
            f"{row.method}  state {row.trial_id}",
            f"t = {frame.time_s:5.2f} s   gripper distance "
            f"{100 * frame.gripper_distance_m:5.1f} cm",
        ]
        if sever_s is not None and frame.time_s >= sever_s:
            lines.append(f"SEVERED at t = {sever_s:.2f} s")
        draw.rectangle((0, 0, image.width, 18 * len(lines) + 6), fill=(255, 255, 255))
        for k, line in enumerate(lines):
            colour = (200, 0, 0) if line.startswith("SEVERED") else (0, 0, 0)
            draw.text((6, 4 + 18 * k), line, fill=colour)
        images.append(np.asarray(image))
    return images


def _side_by_side(panels: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Frames of several replays next to each other; a replay that ended holds its last."""
    length = max(len(panel) for panel in panels)
    return [np.hstack([panel[min(k, len(panel) - 1)] for panel in panels]) for k in range(length)]


def _save_gif(images: list[np.ndarray], path: Path, duration_ms: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = [Image.fromarray(image) for image in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)


def _save_strip(panels: list[list[np.ndarray]], path: Path) -> None:
    """STRIP_FRAMES rows, each method's column spread over its own replay: a replay that
    ended early (a severed rope) shows its own frames, not its last one held."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = min(STRIP_FRAMES, max(len(panel) for panel in panels))
    columns = []
    for panel in panels:
        picks = np.linspace(0, len(panel) - 1, min(rows, len(panel))).round().astype(int)
        blank = np.full_like(panel[0], 255)
        columns.append([panel[k] for k in picks] + [blank] * (rows - len(picks)))
    Image.fromarray(np.vstack([np.hstack(row) for row in zip(*columns, strict=True)])).save(path)
