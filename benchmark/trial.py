"""One trial: a test rope state, observed, planned by each method, executed and measured.

`run_state` returns one row per method (the columns of `COLUMNS`, SI units); whatever goes
wrong becomes the row's status and error message, never an exception.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from benchmark.config import BenchConfig
from benchmark.demonstration import Demonstration, shaft_position
from benchmark.grid import RopeState
from benchmark.methods import Plan, make_plans, max_gripper_distance
from sim.execute import Execution, execute
from sim.scene import Scene
from tsmrpm import shape_distortion

STATE_COLUMNS = ("p0_x_m", "p0_y_m", "theta0_deg", "l0_m", "theta_c_deg")
COLUMNS = (
    "trial_id",
    "task",
    "method",
    *STATE_COLUMNS,
    "registration_s",
    "distortion",
    "max_gripper_distance_m",
    "overstretched",
    "max_executed_distance_m",
    "severed",
    "severed_frame",
    "grasp_index",
    "ik_max_error_m",
    "sim_steps",
    "status",
    "error",
    "wall_s",
)
TIMING_COLUMNS = ("registration_s", "wall_s")


def observe(state: RopeState, trial_id: int, config: BenchConfig) -> tuple[np.ndarray, np.ndarray]:
    """The observed point cloud of the test rope (planar, root first) and the rope node each
    point belongs to. Noise and dropped points are seeded per trial; the root is always seen."""
    rope = config.simulation.rope
    nodes = state.nodes(rope.length_m, rope.segments)
    rng = np.random.default_rng([config.seed, trial_id])
    observed = nodes + rng.normal(0.0, config.noise_std_m, nodes.shape)
    kept = np.flatnonzero(
        (rng.random(len(nodes)) >= config.drop_fraction) | (np.arange(len(nodes)) == 0)
    )
    return observed[kept], kept


def run_state(trial_id: int, config: BenchConfig, demo: Demonstration, scene: Scene) -> list[dict]:
    """Rows for every method of `config` on state `trial_id`."""
    started = time.perf_counter()
    state = config.grid.state(trial_id)
    base = {"trial_id": trial_id, "task": config.task, "method": ""}
    base.update({column: getattr(state, column) for column in STATE_COLUMNS})
    try:
        observed, kept = observe(state, trial_id, config)
        plans = make_plans(config.methods, demo, observed, config.registration)
    except Exception as error:  # noqa: BLE001 - a failed trial is a row
        message = _message(error)
        seconds = time.perf_counter() - started
        return [
            _row(base, method, status="error", error=message, wall_s=seconds)
            for method in config.methods
        ]
    planning_s = time.perf_counter() - started
    rows = []
    for method in config.methods:
        method_started = time.perf_counter()
        try:
            row, _ = _execute(
                base, method, plans[method], state, observed, kept, demo, config, scene
            )
        except Exception as error:  # noqa: BLE001 - a failed trial is a row
            row = _row(base, method, status="error", error=_message(error))
        row["wall_s"] = time.perf_counter() - method_started + planning_s / len(config.methods)
        rows.append(row)
    return rows


@dataclass(frozen=True)
class Replay:
    """One trial run again with everything it produced: its row, the method's plan, the
    execution (with the rope at every frame) and the observed cloud."""

    row: dict
    plan: Plan
    execution: Execution
    observed: np.ndarray


def replay(
    trial_id: int,
    method: str,
    config: BenchConfig,
    demo: Demonstration,
    scene: Scene,
    on_tick: Callable[[], None] | None = None,
) -> Replay:
    """Run one (state, method) trial as the sweep does; exceptions propagate."""
    state = config.grid.state(trial_id)
    base = {"trial_id": trial_id, "task": config.task, "method": method}
    base.update({column: getattr(state, column) for column in STATE_COLUMNS})
    started = time.perf_counter()
    observed, kept = observe(state, trial_id, config)
    plan = make_plans((method,), demo, observed, config.registration)[method]
    row, execution = _execute(
        base, method, plan, state, observed, kept, demo, config, scene, on_tick
    )
    row["wall_s"] = time.perf_counter() - started
    return Replay(row=row, plan=plan, execution=execution, observed=observed)


def _execute(
    base, method, plan: Plan, state, observed, kept, demo, config, scene, on_tick=None
) -> tuple[dict, Execution]:
    root_pose = (state.p0_x_m, state.p0_y_m, np.radians(state.theta0_deg))
    rope = config.simulation.rope
    nodes = state.nodes(rope.length_m, rope.segments)
    shaft = shaft_position(config.task, nodes, config.simulation)
    planned_distance = max_gripper_distance(plan, observed)
    result = execute(
        scene,
        nodes,
        root_pose,
        int(kept[plan.grasp_index]),
        plan.waypoints,
        plan.yaws,
        shaft_xy=None if shaft is None else tuple(shaft),
        on_tick=on_tick,
    )
    distortion = float("nan")
    if result.status == "ok":
        distortion = shape_distortion(
            demo.final_nodes[:, :2],
            _to_root_frame(result.final_nodes[:, :2], root_pose),
            replace(config.registration, rotation_starts=1),
        )
    row = _row(
        base,
        method,
        registration_s=plan.registration_s,
        distortion=distortion,
        max_gripper_distance_m=planned_distance,
        overstretched=int(planned_distance > rope.length_m),
        max_executed_distance_m=result.max_executed_distance_m,
        severed=int(result.severed),
        severed_frame=result.severed_frame,
        grasp_index=int(kept[plan.grasp_index]),
        ik_max_error_m=result.ik_max_error_m,
        sim_steps=result.steps,
        status=result.status,
        error=result.error,
    )
    return row, result


def _row(base: dict, method: str, **values) -> dict:
    row = dict.fromkeys(COLUMNS, "")
    row.update(base, method=method, **values)
    return row


def _to_root_frame(points: np.ndarray, root_pose) -> np.ndarray:
    """Planar points in the frame of the root pose (origin at P0, x along theta0); the
    training rope's root frame is the world frame, so final shapes compare directly."""
    x, y, theta = root_pose
    c, s = np.cos(theta), np.sin(theta)
    return (points - [x, y]) @ np.array([[c, -s], [s, c]])


def _message(error: Exception) -> str:
    """One line: the exception and where it was raised."""
    frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({frame.filename.rsplit('/', 1)[-1]}:{frame.lineno})" if frame else ""
    return f"{type(error).__name__}: {error}{where}".replace("\n", " ")
