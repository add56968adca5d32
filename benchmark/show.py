"""Replaying one trial: in the PyBullet GUI, or headless into an animated GIF or a PNG strip."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PIL import Image
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.sim.render import snapshot
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.trial import TrialOutcome, replay

FRAME_EVERY_S = 0.05  # simulated seconds between rendered frames
STRIP_FRAMES = 6


def show(
    config: BenchConfig,
    demos: Path,
    trial_id: int,
    method: str,
    gui: bool = False,
    gif: Path | None = None,
    png: Path | None = None,
) -> TrialOutcome:
    """Run the trial; in the GUI at real time, rendering frames for `gif` and `png`."""
    demo = load_or_record(demos, config.task, config.demo_frames, config.simulation)
    images: list[np.ndarray] = []
    ticks = [0]
    every = max(1, round(FRAME_EVERY_S / config.simulation.time_step_s))
    state = config.grid.state(trial_id)
    target = (state.p0_x_m + 0.15, state.p0_y_m + 0.1, 0.0)
    with Scene(config.simulation, gui=gui) as scene:

        def on_tick() -> None:
            ticks[0] += 1
            if gui:
                time.sleep(config.simulation.time_step_s)
            if (gif or png) and ticks[0] % every == 0:
                images.append(snapshot(scene.client, target, view="perspective"))

        result = replay(trial_id, method, config, demo, scene, on_tick=on_tick)
    if (gif or png) and not images:
        raise RuntimeError(f"trial {trial_id} ended before a frame was rendered")
    if gif:
        _save_gif(images, Path(gif), duration_ms=round(1e3 * FRAME_EVERY_S))
    if png:
        _save_strip(images, Path(png))
    return result


def _save_gif(images: list[np.ndarray], path: Path, duration_ms: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = [Image.fromarray(image) for image in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)


def _save_strip(images: list[np.ndarray], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    picks = np.linspace(0, len(images) - 1, min(STRIP_FRAMES, len(images))).round().astype(int)
    Image.fromarray(np.hstack([images[k] for k in picks])).save(path)
