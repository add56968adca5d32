"""Speed figures: registration time, and the cost of a simulation step with both arms tracking.

Each figure is the median of repeats, next to a baseline measured in the same process: the
paper's plain TPS-RPM (one start, no affine term) for registration, the rope and table alone
for the simulation.
"""

from __future__ import annotations

import time

import numpy as np
from tsmrpm_bench.grid import PAPER_GRID, TRAINING_STATE, straightening_demo
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import execute
from tsmrpm_bench.sim.scene import Scene

from tsmrpm import RPMConfig, tps_rpm, tsm_transfer

PLAIN = RPMConfig(affine_regularization=0.0, rotation_starts=1)


def _median_seconds(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def registration_times(states: int = 20) -> dict:
    """Median seconds per tps_rpm call (default and plain) over `states` grid states."""
    train = TRAINING_STATE.nodes()
    ids = np.linspace(0, len(PAPER_GRID) - 1, states).astype(int)
    tests = [PAPER_GRID.state(int(i)).nodes() for i in ids]
    default = np.median([_median_seconds(lambda t=t: tps_rpm(train, t), 1) for t in tests])
    plain = np.median([_median_seconds(lambda t=t: tps_rpm(train, t, PLAIN), 1) for t in tests])
    return {
        "registration_default_s": float(default),
        "registration_plain_s": float(plain),
        "default_over_plain": float(default / plain),
    }


def simulation_step_cost(trials: int = 3, config: SimConfig = SimConfig()) -> dict:
    """Milliseconds per step executing TSM-RPM plans (both arms tracking by IK every tick),
    against stepping the same scene with the arms idle; and the cost of a rebuild."""
    demo = straightening_demo()
    per_step, idle_per_step, rebuild = [], [], []
    with Scene(config) as scene:
        for trial in range(trials):
            state = PAPER_GRID.state(1000 * trial + 123)
            nodes = state.nodes()
            root_pose = (state.p0_x_m, state.p0_y_m, np.radians(state.theta0_deg))
            plan = tsm_transfer(demo, nodes, 20).positions
            started = time.perf_counter()
            result = execute(scene, nodes, root_pose, 20, plan)
            per_step.append((time.perf_counter() - started) / max(result.steps, 1))
            started = time.perf_counter()
            scene.build(nodes, root_pose)
            rebuild.append(time.perf_counter() - started)
            steps = result.steps
            started = time.perf_counter()
            for _ in range(steps):
                scene.step()
            idle_per_step.append((time.perf_counter() - started) / steps)
    step_ms = 1e3 * float(np.median(per_step))
    idle_ms = 1e3 * float(np.median(idle_per_step))
    return {
        "step_ms_tracking": step_ms,
        "step_ms_idle": idle_ms,
        "tracking_over_idle": step_ms / idle_ms,
        "wall_s_per_simulated_s": step_ms / 1e3 * (1.0 / config.time_step_s),
        "rebuild_ms": 1e3 * float(np.median(rebuild)),
    }
