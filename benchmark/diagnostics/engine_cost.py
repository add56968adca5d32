"""What each engine costs: a physics step with the rope at rest, a step with the free arm
tracking by IK (one tick of `sim.execute.Run.reach` on the paper's rope), and one of the
paper's trials with each of its two methods, in one process, one thread, medians of
`rounds` in which the engines take turns. The ratios are against PyBullet, measured in the
same process.

    python -m tsmrpm_bench.diagnostics.engine_cost [--rounds 5] [--trials 11,517,2121]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from tsmrpm_bench.config import parse_config
from tsmrpm_bench.demonstration import record
from tsmrpm_bench.engines import ENGINES, open_scene
from tsmrpm_bench.grid import TRAINING_STATE
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.sim.records import Grasp, Motion, Step
from tsmrpm_bench.trial import run_trial

IDLE_STEPS = 600
TRACKED_STEPS = 120


def measure(rounds: int = 5, trials: tuple[int, ...] = (11, 517, 2121)) -> list[dict]:
    """Per engine: the median seconds of an idle step, a tracked step and a trial; the engines
    take turns within each round, so that a change in the machine's load falls on both."""
    from contextlib import ExitStack

    from threadpoolctl import threadpool_limits

    names = ENGINES.names()
    times: dict[str, dict[str, list[float]]] = {
        name: {"idle": [], "tracked": [], "trial": []} for name in names
    }
    with threadpool_limits(1), ExitStack() as stack:
        configs = {name: parse_config({"simulation": {"engine": name}}) for name in names}
        scenes = {name: stack.enter_context(open_scene(configs[name].simulation)) for name in names}
        demos = {
            name: record(configs[name].task_object, configs[name].demo_frames, scenes[name])
            for name in names
        }
        for _ in range(rounds):
            for name in names:
                scene, measured = scenes[name], times[name]
                measured["idle"].append(_idle_step(scene))
                measured["tracked"].append(_tracked_step(scene))
                started = time.perf_counter()
                for trial_id in trials:
                    run_trial(configs[name].trial(trial_id), demos[name], scene)
                measured["trial"].append((time.perf_counter() - started) / len(trials))
    return [
        {
            "engine": name,
            "idle_step_ms": 1e3 * statistics.median(times[name]["idle"]),
            "tracked_step_ms": 1e3 * statistics.median(times[name]["tracked"]),
            "trial_s": statistics.median(times[name]["trial"]),
        }
        for name in names
    ]


def _idle_step(scene) -> float:
    nodes = TRAINING_STATE.nodes(scene.config.rope.length_m, scene.config.rope.segments)
    Run.start(scene, nodes, (0.0, 0.0, 0.0))
    started = time.perf_counter()
    for _ in range(IDLE_STEPS):
        scene.step()
    return (time.perf_counter() - started) / IDLE_STEPS


def _tracked_step(scene) -> float:
    """A tick of the free arm tracking a straight line at the paper's speed, the rope held."""
    nodes = TRAINING_STATE.nodes(scene.config.rope.length_m, scene.config.rope.segments)
    run = Run.start(scene, nodes, (0.0, 0.0, 0.0))
    end = np.r_[nodes[-1], scene.config.rope.radius_m]
    step = Step(
        grasps=(Grasp("root", 0, 0.0, rigid=True), Grasp("free", len(nodes) - 1, np.pi / 2)),
        motions=(Motion("free", end[None], np.array([np.pi / 2])),),
    )
    run.begin_step(step)
    target = end + [-0.1, 0.0, 0.05]
    speed = scene.config.max_tcp_speed_m_s * scene.config.time_step_s
    started = time.perf_counter()
    for tick in range(TRACKED_STEPS):
        here = end + min(1.0, (tick + 1) * speed / 0.112) * (target - end)
        run.track(run.arm("free"), here, np.pi / 2)
        run.tick(0)
    return (time.perf_counter() - started) / TRACKED_STEPS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--trials", default="11,517,2121", help="trial ids of the paper config")
    args = parser.parse_args(argv)
    trials = tuple(int(text) for text in args.trials.split(","))
    rows = measure(args.rounds, trials)
    base = next(row for row in rows if row["engine"] == "pybullet")
    print("engine    idle step (ms)  tracked step (ms)  trial (s)  ratios to pybullet")
    for row in rows:
        ratios = "  ".join(
            f"{row[key] / base[key]:.2f}" for key in ("idle_step_ms", "tracked_step_ms", "trial_s")
        )
        print(
            f"{row['engine']:9s} {row['idle_step_ms']:14.3f} {row['tracked_step_ms']:18.3f} "
            f"{row['trial_s']:10.3f}  {ratios}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
