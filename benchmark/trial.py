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
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import Demonstration, shaft_position
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.methods import Plan, make_plans, max_gripper_distance
from tsmrpm_bench.sim.execute import Execution, execute
from tsmrpm_bench.sim.scene import Scene, root_frame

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


@dataclass(frozen=True)
class Observation:
    """The observed point cloud of a test rope.

    Attributes
    ----------
    points : (N', 2) array
        The observed nodes, root first.
    node_indices : (N',) array
        The rope node each point belongs to.
    nodes : (N + 1, 2) array
        Where the rope's nodes really are.
    """

    points: np.ndarray
    node_indices: np.ndarray
    nodes: np.ndarray


def observe(state: RopeState, trial_id: int, config: BenchConfig) -> Observation:
    """Observe the test rope of `state`: Gaussian noise and dropped points, seeded per trial
    with ``np.random.default_rng([seed, trial_id])``; the root is always seen."""
    rope = config.simulation.rope
    nodes = state.nodes(rope.length_m, rope.segments)
    rng = np.random.default_rng([config.seed, trial_id])
    noisy = nodes + rng.normal(0.0, config.noise_std_m, nodes.shape)
    kept = np.flatnonzero(
        (rng.random(len(nodes)) >= config.drop_fraction) | (np.arange(len(nodes)) == 0)
    )
    return Observation(points=noisy[kept], node_indices=kept, nodes=nodes)


def run_state(trial_id: int, config: BenchConfig, demo: Demonstration, scene: Scene) -> list[dict]:
    """Rows for every method of `config` on state `trial_id` (the columns of COLUMNS)."""
    started = time.perf_counter()
    state = config.grid.state(trial_id)
    base = state_columns(trial_id, config, state)
    try:
        observation = observe(state, trial_id, config)
        plans = make_plans(config.methods, demo, observation.points, config.registration)
    except Exception as error:  # noqa: BLE001 - a failed trial is a row
        seconds = time.perf_counter() - started
        return [
            make_row(base, method, status="error", error=_message(error), wall_s=seconds)
            for method in config.methods
        ]
    planning_s = time.perf_counter() - started
    rows = []
    for method in config.methods:
        method_started = time.perf_counter()
        plan = plans[method]
        if isinstance(plan, Exception):
            row = make_row(base, method, status="error", error=_message(plan))
        else:
            try:
                row, _ = _execute(base, method, plan, state, observation, demo, config, scene)
            except Exception as error:  # noqa: BLE001 - a failed trial is a row
                row = make_row(base, method, status="error", error=_message(error))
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
    observation: Observation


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
    base = state_columns(trial_id, config, state)
    started = time.perf_counter()
    observation = observe(state, trial_id, config)
    plan = make_plans((method,), demo, observation.points, config.registration)[method]
    if isinstance(plan, Exception):
        raise plan
    row, execution = _execute(base, method, plan, state, observation, demo, config, scene, on_tick)
    row["wall_s"] = time.perf_counter() - started
    return Replay(row=row, plan=plan, execution=execution, observation=observation)


def _execute(
    base, method, plan: Plan, state, observation, demo, config, scene, on_tick=None
) -> tuple[dict, Execution]:
    root_pose = (state.p0_x_m, state.p0_y_m, np.radians(state.theta0_deg))
    nodes = observation.nodes
    grasp_index = int(observation.node_indices[plan.grasp_index])
    shaft = shaft_position(config.task, nodes, config.simulation)
    planned_distance = max_gripper_distance(nodes[0], nodes[grasp_index], plan.waypoints)
    result = execute(
        scene,
        nodes,
        root_pose,
        grasp_index,
        plan.waypoints,
        plan.yaws,
        shaft_xy=None if shaft is None else tuple(shaft),
        on_tick=on_tick,
    )
    status, error, distortion = result.status, result.error, float("nan")
    if status == "ok":
        try:
            distortion = shape_distortion(
                demo.final_nodes[:, :2],
                _to_root_frame(result.final_nodes[:, :2], root_pose),
                replace(config.registration, rotation_starts=1),
            )
        except Exception as failure:  # noqa: BLE001 - the measurements so far are kept
            status, error = "error", f"shape distortion: {_message(failure)}"
    row = make_row(
        base,
        method,
        registration_s=plan.registration_s,
        distortion=distortion,
        max_gripper_distance_m=planned_distance,
        overstretched=int(planned_distance > config.simulation.rope.length_m),
        max_executed_distance_m=result.max_executed_distance_m,
        severed=int(result.severed),
        severed_frame=result.severed_frame,
        grasp_index=grasp_index,
        ik_max_error_m=result.ik_max_error_m,
        sim_steps=result.steps,
        status=status,
        error=error,
    )
    return row, result


def make_row(base: dict, method: str, **values) -> dict:
    """A row of COLUMNS: the state columns `base`, the method, `values`; the rest empty."""
    row = dict.fromkeys(COLUMNS, "")
    row.update(base, method=method, **values)
    return row


def state_columns(trial_id: int, config: BenchConfig, state: RopeState) -> dict:
    """The columns that identify a row's trial: its id, task and the five state values."""
    base = {"trial_id": trial_id, "task": config.task}
    base.update({column: getattr(state, column) for column in STATE_COLUMNS})
    return base


def _to_root_frame(points: np.ndarray, root_pose) -> np.ndarray:
    """Planar points in the frame of the root pose (origin at P0, x along theta0); the
    training rope's root frame is the world frame, so final shapes compare directly."""
    origin, rotation = root_frame(root_pose)
    return (points - origin) @ rotation


def _message(error: Exception) -> str:
    """One line: the exception and where it was raised."""
    frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({frame.filename.rsplit('/', 1)[-1]}:{frame.lineno})" if frame else ""
    return f"{type(error).__name__}: {error}{where}".replace("\n", " ")
