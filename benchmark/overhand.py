"""The `overhand` task: an overhand knot tied by both arms in four steps, in 3D, on MuJoCo.

1. **Loop**: the root arm clamps the root; the free arm takes the end, lifts it, carries it
   round a circle and sets it down across the standing part, then drags it on: the rope
   crosses itself once, the end on top.
2. **Tuck**: the root arm lets go of the root and takes node B of the loop, a quarter of the
   way round it from the crossing, and lifts it as a bridge, drawn back from node C on the
   loop's far side. Meanwhile the free arm, still holding the end, passes it under the bridge
   to between the bridge and C, rises, carries it over C's strand and sets it down beyond.
3. **Pull**: both arms take the ends again (root and free end) and draw them apart at 2 cm
   height, until they are `PULL_APART_M` apart: the knot closes.
4. **Rest**: both let go, and the rope rests `REST_S` free on the table.

A trial succeeds (`tied`) when every step ran to its end, the rope did not sever, and the
final rope, after the rest, is a trefoil (`tsmrpm.knot_type`). The rope is 60 capsules of
1 cm, which PyBullet does not keep right (its 31 segments at most), so the task simulates on
MuJoCo. The gripper moves at 0.2 m/s: at 0.3 m/s the pull severs the rope.

The teacher cannot see the rope: its tuck and pull start where its loop left the training
rope, measured once on MuJoCo (`AFTER_LOOP`, `AFTER_TUCK`). Each step's geometry is a
function of where the rope's nodes lie (`loop_path`, `tuck_paths`, `pull_paths`), so a
reader may replan it on any rope. The test ropes are drawn from the run's seed around the
straight training rope, as the loop task's are (`loop.BentRope`), within a smaller spread.

Besides the built-in methods, which plan both arms of a step (`methods.arms_plan`), the module
registers `overhand-teacher` (`ReplannedTeacher`): the choreography replanned on the rope as
observed before each step, with no demonstration, the task's ceiling.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from tsmrpm_bench.grid import StateGrid
from tsmrpm_bench.loop import BENT_ROPE_COLUMNS, BentRope, BentRopeSpread
from tsmrpm_bench.methods import MethodDefaults, register_method
from tsmrpm_bench.records import (
    Column,
    Demonstration,
    Observation,
    Plan,
    PlannedGrasp,
    Scores,
    Status,
    TrialResult,
    error_message,
)
from tsmrpm_bench.sim.config import OVERSTRETCH_ROUNDING_M, RopeConfig, SimConfig
from tsmrpm_bench.sim.records import Cylinder, Execution, Grasp, Motion, Step
from tsmrpm_bench.tasks import (
    FAILED_PENALTY,
    REWARD_PENALTY,
    RopeTask,
    SampledStates,
    crossings_from_above,
    register_task,
)

from tsmrpm import knot_type

# 60 capsules of 1 cm (60 cm), 4 mm thick, colliding with each other.
OVERHAND_ROPE = RopeConfig(
    segments=60, segment_length_m=0.01, radius_m=0.004, shape="capsule", self_collision=True
)
# The root arm stands back and to the right of the root, so that it reaches the loop's bridge;
# the free arm beside the loop, as the loop task's.
OVERHAND_SIMULATION = SimConfig(
    engine="mujoco",
    rope=OVERHAND_ROPE,
    root_arm_base=(-0.45, -0.10, 0.0),
    free_arm_base=(0.20, 0.55, -np.pi / 2),
    max_tcp_speed_m_s=0.2,
)

# Waypoints: a path's legs are split so that no leg is longer than this.
LEG_M = 0.02
# Step 1 (root frame): the end is carried at LOOP_LIFT_M round a circle about LOOP_CENTRE of
# radius LOOP_RADIUS_M from LOOP_START_DEG to LOOP_END_DEG (LOOP_ARC_POINTS points), set down
# at PLACE_M and dragged by LOOP_DRAG.
LOOP_CENTRE = (0.14, 0.08)
LOOP_RADIUS_M = 0.08
LOOP_LIFT_M = 0.08
LOOP_START_DEG, LOOP_END_DEG = -60.0, 255.0
LOOP_ARC_POINTS = 24
LOOP_DRAG = (0.0, -0.15)
PLACE_M = 0.012
# Step 2: the bridge node B and the node C it is lifted away from, on the training rope.
BRIDGE_NODE, OVER_NODE = 24, 39
BRIDGE_LIFT_M = 0.06  # the bridge's height
BRIDGE_SPREAD_M = 0.03  # how far it is drawn back from C
TUCK_ENTRY_M = 0.04  # where the end enters, before the bridge
TUCK_OVER_M = 0.05  # where it is set down, beyond C
TUCK_LOW_M = 0.012  # the end's height under the bridge
TUCK_HIGH_M = 0.07  # its height over C's strand
# The replanning teacher takes the bridge this far round the loop from its crossing.
BRIDGE_FRACTION = 0.25
# Step 3: the ends are drawn apart at PULL_HEIGHT_M until PULL_APART_M apart.
PULL_HEIGHT_M = 0.02
PULL_APART_M = 0.40
# Step 4: the rope rests free.
REST_S = 1.0

# Where the teacher's steps leave the training rope (world frame = its root frame), measured
# with MuJoCo 4.2.0 and OVERHAND_SIMULATION: after the loop, nodes B, C and the end; after the
# tuck, the root and the end.
AFTER_LOOP = {
    BRIDGE_NODE: (0.2303, 0.0037, 0.004),
    OVER_NODE: (0.2119, 0.0321, 0.004),
    OVERHAND_ROPE.segments: (0.1185, -0.1465, 0.0122),
}
AFTER_TUCK = {0: (0.0315, -0.0211, 0.004), OVERHAND_ROPE.segments: (0.1848, 0.074, 0.0122)}

# The test ropes, around the straight training rope: P0 within 2 cm, theta0 within 10 deg,
# two bends of up to 20 deg either way, each anywhere from 15 cm after the root to 15 cm
# before the end.
OVERHAND_SPREAD = BentRopeSpread(OVERHAND_ROPE.length_m, 0.02, 10.0, 20.0, 0.15)


def legs(corners: Sequence[Any]) -> np.ndarray:
    """Waypoints (T, 3) through `corners`, each leg split into equal parts of at most LEG_M."""
    array = np.asarray(corners, dtype=float)
    points = [array[0]]
    for start, end in zip(array[:-1], array[1:], strict=True):
        parts = max(1, int(np.ceil(np.linalg.norm(end - start) / LEG_M)))
        points.extend(start + t * (end - start) for t in np.linspace(0, 1, parts + 1)[1:])
    return np.array(points)


def loop_path(end: np.ndarray) -> np.ndarray:
    """Step 1's path of the free end from where it lies, `end` (3,), in the training rope's
    root frame (T, 3)."""
    angles = np.radians(np.linspace(LOOP_START_DEG, LOOP_END_DEG, LOOP_ARC_POINTS))
    circle = np.column_stack(
        [
            LOOP_CENTRE[0] + LOOP_RADIUS_M * np.cos(angles),
            LOOP_CENTRE[1] + LOOP_RADIUS_M * np.sin(angles),
            np.full(LOOP_ARC_POINTS, LOOP_LIFT_M),
        ]
    )
    down = [*circle[-1, :2], PLACE_M]
    dragged = [*(circle[-1, :2] + LOOP_DRAG), PLACE_M]
    return legs([end, *circle, down, dragged])


def tuck_paths(
    bridge: np.ndarray, over: np.ndarray, end: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Step 2's paths (free arm's, root arm's), as many waypoints each, from where the
    bridge node, the node it is drawn away from and the end lie (each (3,)). First the bridge
    rises while the end waits; then the end passes under it, rises and crosses over."""
    away = over[:2] - bridge[:2]
    away = away / np.linalg.norm(away)
    top_xy = bridge[:2] - BRIDGE_SPREAD_M * away
    entry = top_xy - TUCK_ENTRY_M * away
    inside = 0.5 * (top_xy + over[:2])
    beyond = over[:2] + TUCK_OVER_M * away
    top = [*top_xy, BRIDGE_LIFT_M]
    end_corners = [
        [*end[:2], TUCK_LOW_M],
        [*entry, TUCK_LOW_M],
        [*inside, TUCK_LOW_M],
        [*inside, TUCK_HIGH_M],
        [*beyond, TUCK_HIGH_M],
        [*beyond, PLACE_M],
    ]
    bridge_corners = [top, top, top, top, top, [*top_xy, PLACE_M]]
    rise = legs([bridge, top])
    free, root = [np.tile(end, (len(rise), 1))], [rise]
    for k in range(len(end_corners)):
        first_end = end if k == 0 else np.asarray(end_corners[k - 1])
        first_bridge = np.asarray(top if k == 0 else bridge_corners[k - 1], dtype=float)
        end_leg, bridge_leg = np.asarray(end_corners[k]), np.asarray(bridge_corners[k], float)
        longest = max(
            np.linalg.norm(end_leg - first_end), np.linalg.norm(bridge_leg - first_bridge)
        )
        parts = max(1, int(np.ceil(longest / LEG_M)))
        t = np.linspace(0, 1, parts + 1)[1:, None]
        free.append(first_end + t * (end_leg - first_end))
        root.append(first_bridge + t * (bridge_leg - first_bridge))
    return np.vstack(free), np.vstack(root)


def pull_paths(root: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 3's paths (free arm's, root arm's), as many waypoints each, from where the root
    and the end lie (each (3,)): each rises to PULL_HEIGHT_M and is drawn out along the line
    joining them until they are PULL_APART_M apart."""
    along = end[:2] - root[:2]
    gap = float(np.linalg.norm(along))
    along = along / gap
    each = max(0.0, (PULL_APART_M - gap) / 2)
    middle = 0.5 * (root[:2] + end[:2])
    root_out = [*(middle - (gap / 2 + each) * along), PULL_HEIGHT_M]
    end_out = [*(middle + (gap / 2 + each) * along), PULL_HEIGHT_M]
    root_path = legs([root, [*root[:2], PULL_HEIGHT_M], root_out])
    end_path = legs([end, [*end[:2], PULL_HEIGHT_M], end_out])
    count = max(len(root_path), len(end_path))
    return _resampled(end_path, count), _resampled(root_path, count)


def _resampled(path: np.ndarray, count: int) -> np.ndarray:
    """`count` waypoints along `path` (T, 3), evenly by index."""
    at = np.linspace(0, len(path) - 1, count)
    return np.column_stack([np.interp(at, np.arange(len(path)), path[:, j]) for j in range(3)])


OVERHAND_SCORES = (
    Column(
        "tied",
        "bool",
        "True when every step ran to its end, the rope did not sever, and the final rope, "
        "after both arms let go and it rested, is a trefoil",
        summary="rate",
        label="knot tied",
    ),
    Column(
        "knot",
        "str",
        "tsmrpm.knot_type of the final rope (closed far outside): unknot, trefoil, "
        "figure-eight or other",
    ),
    Column(
        "knot_held",
        "str",
        "tsmrpm.knot_type of the rope at rest after the pull, while both arms still hold it",
    ),
    Column(
        "steps_completed",
        "int",
        "steps executed to their end, of the demonstration's",
        summary="spread",
        label="steps done",
        digits=2,
    ),
    Column(
        "failed_step",
        "int",
        "the step the trial stopped in (0 the first: unplannable, unreachable, severed or a "
        "simulation error); empty where every step ran",
    ),
    Column(
        "max_gripper_distance_m",
        "float",
        "largest straight-line (3D) distance between the grippers along the plans, where both "
        "hold the rope (m)",
    ),
    Column(
        "max_stretch",
        "float",
        "largest ratio of that distance to the length of rope between the nodes they hold",
    ),
    Column(
        "overstretched",
        "bool",
        "True when a plan takes the grippers farther apart than the rope between the nodes "
        "they hold (max_stretch above 1, by more than rounding)",
        summary="rate",
    ),
    Column(
        "max_executed_distance_m",
        "float",
        "largest 3D distance between the grippers at the waypoints reached, where both hold "
        "the rope (m)",
    ),
    Column(
        "max_executed_stretch",
        "float",
        "largest ratio of that distance to the length of rope between the held nodes",
    ),
    Column(
        "severed",
        "bool",
        "True when the simulated rope severed (a hold's force over the tensile limit, or the "
        "grippers farther apart than the rope's length), or the grippers were, at a waypoint "
        "reached, farther apart than the rope between the held nodes by more than "
        "sever_tolerance_m",
        summary="rate",
    ),
    Column(
        "severed_step", "int", "the step in which it severed (0 the first); empty if it did not"
    ),
    Column(
        "grasp_nodes",
        "str",
        "the nodes each step's grasps took, by arm ('root:0 free:60'), steps apart by '|'",
    ),
)


@dataclass(frozen=True)
class Overhand(RopeTask):
    """Tie an overhand knot with both arms in four steps in 3D (see the module docstring)."""

    name: str = "overhand"
    training_state: BentRope = BentRope(0.0, 0.0, 0.0, OVERHAND_ROPE.length_m / 2, 0.0)
    test_ropes: int = 200

    simulation: ClassVar[SimConfig] = OVERHAND_SIMULATION
    state_columns: ClassVar[tuple[Column, ...]] = BENT_ROPE_COLUMNS
    scores: ClassVar[tuple[Column, ...]] = OVERHAND_SCORES

    def states(self, grid: StateGrid, seed: int) -> SampledStates:
        return SampledStates(self.test_ropes, seed, OVERHAND_SPREAD.sample)

    def fixtures(self, nodes, config) -> tuple[Cylinder, ...]:
        return ()

    def teacher(self, frames: int, config: SimConfig) -> tuple[Step, ...]:
        """The four steps on the training rope. Their legs are split into waypoints of at
        most LEG_M, so `frames` is not used; the tuck and the pull start where the loop and
        the tuck leave the training rope (`AFTER_LOOP`, `AFTER_TUCK`)."""
        end = config.rope.segments
        if end != OVERHAND_ROPE.segments:
            raise ValueError(
                f"Expected the overhand task's rope of {OVERHAND_ROPE.segments} segments, got "
                f"{end}: its teacher's steps are measured on that rope."
            )
        start = self.training_state.nodes(config.rope.length_m, end)
        loop = loop_path(start[end])
        looped = {node: np.array(where) for node, where in AFTER_LOOP.items()}
        tuck_free, tuck_root = tuck_paths(looped[BRIDGE_NODE], looped[OVER_NODE], looped[end])
        tucked = {node: np.array(where) for node, where in AFTER_TUCK.items()}
        pull_free, pull_root = pull_paths(tucked[0], tucked[end])
        return (
            Step(
                grasps=(Grasp("root", 0, 0.0, rigid=True), Grasp("free", end, 0.0)),
                motions=(Motion("free", loop, np.zeros(len(loop))),),
            ),
            Step(
                releases=("root",),
                grasps=(Grasp("root", BRIDGE_NODE, 0.0, rigid=True),),
                motions=(
                    Motion("free", tuck_free, np.zeros(len(tuck_free))),
                    Motion("root", tuck_root, np.zeros(len(tuck_root))),
                ),
            ),
            Step(
                releases=("root", "free"),
                grasps=(Grasp("root", 0, 0.0, rigid=True), Grasp("free", end, 0.0)),
                motions=(
                    Motion("free", pull_free, np.zeros(len(pull_free))),
                    Motion("root", pull_root, np.zeros(len(pull_root))),
                ),
            ),
            Step(releases=("root", "free"), settle_s=REST_S),
        )

    def reward(self, values: Mapping[str, Any]) -> float:
        """REWARD_PENALTY for a tied knot, minus REWARD_PENALTY for an overstretching plan and
        again for a severed rope; minus FAILED_PENALTY where the trial failed."""
        if values.get("tied") is None or values.get("status", Status.OK) != Status.OK:
            return -FAILED_PENALTY
        penalties = bool(values.get("overstretched")) + bool(values.get("severed"))
        return REWARD_PENALTY * (bool(values["tied"]) - penalties)

    def score(self, result: TrialResult) -> Scores:
        rope = result.trial.simulation.rope
        planned = planned_stretch(result.plans, [o.nodes for o in result.observed], rope)
        values: dict[str, Any] = dict(
            max_gripper_distance_m=planned[0],
            max_stretch=planned[1],
            overstretched=bool(planned[2] > OVERSTRETCH_ROUNDING_M),
            grasp_nodes="|".join(
                " ".join(f"{g.arm}:{g.node}" for g in plan.grasps) for plan in result.plans
            ),
        )
        total = len(result.demonstration.steps)
        execution = result.execution
        if execution is None:
            return Scores({**values, "steps_completed": 0, "failed_step": 0})
        performed = len(execution.step_records)
        ended_early = execution.status != Status.OK or execution.severed
        completed = max(performed - ended_early, 0)
        distance, stretch, excess = executed_stretch(result.plans, execution, rope)
        severed = bool(execution.severed or excess > result.trial.simulation.sever_tolerance_m)
        values.update(
            steps_completed=completed,
            failed_step=completed if completed < total else None,
            max_executed_distance_m=distance,
            max_executed_stretch=stretch,
            severed=severed,
            severed_step=execution.severed_step if execution.severed else None,
        )
        if execution.status != Status.OK:
            return Scores(values)
        try:
            if performed >= 3:
                values["knot_held"] = knot_type(execution.step_records[2].final_nodes)
            values["knot"] = knot = knot_type(execution.final_nodes)
        except Exception as failure:  # noqa: BLE001 - the measurements so far are kept
            return Scores(values, f"knot check: {error_message(failure)}")
        values["tied"] = bool(completed == total and not severed and knot == "trefoil")
        return Scores(values)


def _holds(plans: Sequence[Step]):
    """For each step as sent: the node each arm holds while it moves, by arm."""
    holding: dict[str, int] = {}
    for plan in plans:
        for arm in plan.releases:
            holding.pop(arm, None)
        for grasp in plan.grasps:
            holding[grasp.arm] = grasp.node
        yield plan, dict(holding)


def planned_stretch(
    plans: Sequence[Step], nodes_before: Sequence[np.ndarray], rope: RopeConfig
) -> tuple[float, float, float]:
    """Along the plans where both arms hold the rope: the largest 3D distance between the
    grippers, its largest ratio to the rope between their nodes, and the largest excess over
    that length (m); nan where no plan has both hold. An arm that holds still is where its
    node lay as the step began."""
    distances, ratios, excesses = [], [], []
    for (plan, holding), nodes in zip(_holds(plans), nodes_before, strict=False):
        if len(holding) < 2 or not plan.motions:
            continue
        frames = len(plan.motions[0].waypoints)
        paths = []
        for arm, node in holding.items():
            motion = next((m for m in plan.motions if m.arm == arm), None)
            start = nodes[node]
            if motion is None:
                paths.append(np.tile(start, (frames + 1, 1)))
            else:
                paths.append(np.vstack([start, np.asarray(motion.waypoints)[:, :3]]))
        distance = float(np.linalg.norm(paths[0] - paths[1], axis=1).max())
        between = abs(holding["root"] - holding["free"]) * rope.segment_length_m
        distances.append(distance)
        ratios.append(distance / max(between, 1e-12))
        excesses.append(distance - between)
    if not distances:
        return float("nan"), float("nan"), float("nan")
    return max(distances), max(ratios), max(excesses)


def executed_stretch(
    plans: Sequence[Step], execution: Execution, rope: RopeConfig
) -> tuple[float, float, float]:
    """At the waypoints reached where both arms held the rope: the largest 3D distance
    between the grippers, its largest ratio to the rope between the held nodes, and the
    largest excess over that length (m); nan where none. An arm that holds still is where its
    node is."""
    distances, ratios, excesses = [], [], []
    for (plan, holding), record in zip(_holds(plans), execution.step_records, strict=False):
        if len(holding) < 2 or not len(record.nodes):
            continue
        moving = [motion.arm for motion in plan.motions]
        where = []
        for arm, node in holding.items():
            if arm in moving:
                where.append(record.tcp_positions[moving.index(arm)])
            else:
                where.append(record.nodes[:, node])
        distance = np.linalg.norm(where[0] - where[1], axis=1)
        between = abs(holding["root"] - holding["free"]) * rope.segment_length_m
        distances.append(float(distance.max()))
        ratios.append(float(distance.max()) / max(between, 1e-12))
        excesses.append(float(distance.max()) - between)
    if not distances:
        return float("nan"), float("nan"), float("nan")
    return max(distances), max(ratios), max(excesses)


def bridge_nodes(nodes: np.ndarray) -> tuple[int, int]:
    """Where a rope lying looped at `nodes` (N + 1, 3) is tucked: the bridge node B,
    BRIDGE_FRACTION of the way round the loop from its first crossing seen from above, and
    the node C of the loop's second half nearest B; ValueError where the rope crosses nowhere."""
    crossings = crossings_from_above(nodes)
    if not crossings:
        raise ValueError("Expected the looped rope to cross itself; it crosses nowhere.")
    near, far, _ = crossings[0]
    bridge = int(round(near + BRIDGE_FRACTION * (far - near)))
    second_half = np.arange(int(np.ceil((near + far) / 2)), int(np.floor(far)))
    if not len(second_half):
        raise ValueError(f"Expected a loop of some nodes, got one from {near:.1f} to {far:.1f}.")
    gaps = np.linalg.norm(nodes[second_half, :2] - nodes[bridge, :2], axis=1)
    return bridge, int(second_half[np.argmin(gaps)])


@dataclass(frozen=True)
class ReplannedTeacher(MethodDefaults):
    """The teacher's choreography replanned on the rope as observed before each step, with no
    demonstration: the loop in the frame of the observed root and its first segment, the
    bridge and the node beyond it found on the looped rope (`bridge_nodes`), the tuck and the
    pull from where those nodes lie. The ceiling of the overhand task: what the choreography
    ties where it knows the rope exactly. It needs the rope's nodes in 3D, in order."""

    name: str = "overhand-teacher"
    label: str = "Teacher, replanned on the rope seen"

    def registration(self) -> None:
        return None

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: None,
    ) -> Plan:
        nodes = observation.points
        if not observation.ordered or observation.dim != 3:
            raise ValueError("Expected the rope's nodes in 3D, in order, to replan on.")
        end, yaw = len(nodes) - 1, observation.root_pose[2]
        if step == 0:
            heading = nodes[1, :2] - nodes[0, :2]
            turn = np.arctan2(heading[1], heading[0])
            rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
            local = np.array(nodes[end], dtype=float)
            local[:2] = (local[:2] - nodes[0, :2]) @ rotation
            loop = loop_path(local)
            loop[:, :2] = loop[:, :2] @ rotation.T + nodes[0, :2]
            grasps = (
                PlannedGrasp("root", 0, yaw, True, "rope"),
                PlannedGrasp("free", end, yaw, False, "rope"),
            )
            return Plan(grasps, (Motion("free", loop, np.full(len(loop), yaw)),))
        if step == 1:
            bridge, over = bridge_nodes(nodes)
            free, root = tuck_paths(nodes[bridge], nodes[over], nodes[end])
            motions = (
                Motion("free", free, np.full(len(free), yaw)),
                Motion("root", root, np.full(len(root), yaw)),
            )
            return Plan((PlannedGrasp("root", bridge, yaw, True, "rope"),), motions, ("root",))
        if step == 2:
            free, root = pull_paths(nodes[0], nodes[end])
            grasps = (
                PlannedGrasp("root", 0, yaw, True, "rope"),
                PlannedGrasp("free", end, yaw, False, "rope"),
            )
            motions = (
                Motion("free", free, np.full(len(free), yaw)),
                Motion("root", root, np.full(len(root), yaw)),
            )
            return Plan(grasps, motions, ("root", "free"))
        return Plan((), (), ("root", "free"))


OVERHAND = register_task(Overhand())
REPLANNED_TEACHER = register_method(ReplannedTeacher())
