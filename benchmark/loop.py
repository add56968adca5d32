"""The `loop` task: a rope of its own, planned and scored in 3D over two steps.

The free arm takes the free end, lifts it and carries it round until the rope crosses over
itself, laying a loop on the table; it lets go, takes the end again and pulls it out to draw the
loop tight. Each step is observed and planned anew in 3D (the crossing lifts the rope by its
own thickness). The rope is longer and thinner than the paper's and collides with itself, so
that the crossing holds.

A trial succeeds when its final rope has the demonstration's crossing pattern seen from above
(one crossing, the far part over), and the knot check (`tsmrpm.knot_type`) finds no knot.
The test ropes are drawn from the run's seed around the straight training rope: its pose, two
smooth bends, and where they lie.

This is the nearest task to an overhand knot that this physics and these arms tie reliably
(see the docs' knot study for what an overhand teacher met).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from tsmrpm_bench.grid import ROOT_POSE_COLUMNS, StateGrid
from tsmrpm_bench.records import Column, Scores, Status, TrialResult, error_message
from tsmrpm_bench.sim.config import RopeConfig, SimConfig
from tsmrpm_bench.sim.records import Cylinder, Grasp, Motion, Step
from tsmrpm_bench.tasks import (
    EXECUTION_SCORES,
    FAILED_PENALTY,
    REWARD_PENALTY,
    SHAPE_UNIT,
    RopeTask,
    SampledStates,
    crossings_from_above,
    gripper_distance_3d,
    register_task,
    to_root_frame,
)

from tsmrpm import knot_type, shape_distortion

# 30 capsules of 2 cm (60 cm), 4 mm thick, colliding with each other: PyBullet keeps the
# state of at most 31 segments right (sim.config.PYBULLET_MAX_SEGMENTS).
LOOP_ROPE = RopeConfig(
    segments=30, segment_length_m=0.02, radius_m=0.004, shape="capsule", self_collision=True
)
# The free arm stands beside the loop, across the rope from the root arm. It moves at 0.1 m/s:
# at the paper's 0.3 m/s a strand lifted from under another passes through it (measured,
# tests/sim/test_self_collision.py).
LOOP_SIMULATION = SimConfig(
    rope=LOOP_ROPE, free_arm_base=(0.20, 0.55, -np.pi / 2), max_tcp_speed_m_s=0.10
)

# The teacher's loop (root frame): the end is carried at LIFT_M round a circle about
# LOOP_CENTRE of radius LOOP_RADIUS_M, from LOOP_START_DEG to LOOP_END_DEG, and set down on the
# table at PLACE_M beyond the root side of the rope. Then it pulls the end PULL_M on.
LIFT_M = 0.10
LOOP_CENTRE = (0.35, 0.08)
LOOP_RADIUS_M = 0.14
LOOP_START_DEG, LOOP_END_DEG = -60.0, 250.0
PLACE_M = 0.012
PULL_M = 0.04
PULL_LIFT_M = 0.03
# The bend of a test rope is spread over this arc length (the logistic's scale).
BEND_WIDTH_M = 0.03


@dataclass(frozen=True)
class BentRope:
    """A rope on the table: root at P0 heading theta0, turning smoothly by `bend_deg` (to the
    left for positive angles) around the arc length `bend_at_m`, and by `second_bend_deg`
    around `second_bend_at_m`. Each bend is a logistic of the arc length, which has begun
    before the root: over the study's ropes the first segment heads up to 1.9 deg off theta0,
    and the rope turns up to 1.8 deg short of the bends' sum."""

    p0_x_m: float
    p0_y_m: float
    theta0_deg: float
    bend_at_m: float
    bend_deg: float
    second_bend_at_m: float = 0.0
    second_bend_deg: float = 0.0

    @property
    def root_pose(self) -> tuple[float, float, float]:
        return (self.p0_x_m, self.p0_y_m, float(np.radians(self.theta0_deg)))

    def nodes(self, length_m: float, segments: int) -> np.ndarray:
        """The segment end points (segments + 1, 3), every segment exactly length_m /
        segments, at the loop rope's radius above the table (where it rests)."""
        step = length_m / segments
        middles = (np.arange(segments) + 0.5) * step
        heading = np.full(segments, self.theta0_deg)
        for at, bend in (
            (self.bend_at_m, self.bend_deg),
            (self.second_bend_at_m, self.second_bend_deg),
        ):
            heading += bend / (1.0 + np.exp(-(middles - at) / BEND_WIDTH_M))
        steps = step * np.column_stack([np.cos(np.radians(heading)), np.sin(np.radians(heading))])
        planar = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]) + [self.p0_x_m, self.p0_y_m]
        return np.column_stack([planar, np.full(segments + 1, LOOP_ROPE.radius_m)])


BENT_ROPE_COLUMNS = (
    *ROOT_POSE_COLUMNS,
    Column("bend_at_m", "float", "arc length from the root at which the rope bends (m)"),
    Column("bend_deg", "float", "how far it turns there, to the left for positive (deg)"),
    Column("second_bend_at_m", "float", "arc length of its second bend (m)"),
    Column("second_bend_deg", "float", "how far it turns there (deg)"),
)


@dataclass(frozen=True)
class BentRopeSpread:
    """Test ropes drawn around a straight training rope of `length_m`: P0 within `p0_m`,
    theta0 within `theta0_deg`, two bends of up to `bend_deg` either way, each at least
    `margin_m` from either end."""

    length_m: float
    p0_m: float
    theta0_deg: float
    bend_deg: float
    margin_m: float

    def sample(self, rng: np.random.Generator) -> BentRope:
        """One test rope, its values rounded to 0.1 mm and 1e-4 deg."""
        x, y = rng.uniform(-self.p0_m, self.p0_m, 2)
        theta0 = rng.uniform(-self.theta0_deg, self.theta0_deg)
        at = rng.uniform(self.margin_m, self.length_m - self.margin_m, 2)
        bends = rng.uniform(-self.bend_deg, self.bend_deg, 2)
        values = (x, y, theta0, at[0], bends[0], at[1], bends[1])
        return BentRope(*(round(float(v), 4) for v in values))


# Around the straight training rope: P0 within 3 cm, theta0 within 15 deg, two bends of up to
# 45 deg either way, each anywhere between 10 cm from the root and 10 cm from the end.
LOOP_SPREAD = BentRopeSpread(LOOP_ROPE.length_m, 0.03, 15.0, 45.0, 0.10)


LOOP_SCORES = (
    Column(
        "looped",
        "bool",
        "True when every step ran to its end and the final rope, seen from above, crosses "
        "itself once with the part nearer the free end on top (the demonstration's pattern) "
        "and holds no knot",
        summary="rate",
        label="loop",
    ),
    Column("crossings", "int", "crossings of the final rope seen from above"),
    Column(
        "knot",
        "str",
        "tsmrpm.knot_type of the final rope (closed far outside): unknot, trefoil, "
        "figure-eight or other",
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
        "distortion_m2",
        "float",
        "objective of Eq. (1) registering the demonstration's final shape onto the trial's, "
        "in 3D, both in their root's frame (m^2)",
        summary="spread",
        label="distortion",
        scale=1e5,
        unit=SHAPE_UNIT,
    ),
    Column(
        "max_gripper_distance_m",
        "float",
        "largest straight-line (3D) distance between the grippers along the plans (m)",
    ),
    Column(
        "overstretched",
        "bool",
        "True when that distance exceeds the rope's length",
        summary="rate",
    ),
    *EXECUTION_SCORES,
    Column(
        "severed_step", "int", "the step in which it severed (0 the first); empty if it did not"
    ),
    Column("grasp_nodes", "str", "the rope node the free arm grasped in each step planned"),
)


@dataclass(frozen=True)
class Loop(RopeTask):
    """Lay a loop (the rope crosses over itself) and pull it tight, in two steps in 3D."""

    name: str = "loop"
    training_state: BentRope = BentRope(0.0, 0.0, 0.0, LOOP_ROPE.length_m / 2, 0.0)
    test_ropes: int = 200

    simulation: ClassVar[SimConfig] = LOOP_SIMULATION
    state_columns: ClassVar[tuple[Column, ...]] = BENT_ROPE_COLUMNS
    scores: ClassVar[tuple[Column, ...]] = LOOP_SCORES

    def states(self, grid: StateGrid, seed: int) -> SampledStates:
        return SampledStates(self.test_ropes, seed, LOOP_SPREAD.sample)

    def fixtures(self, nodes, config) -> tuple[Cylinder, ...]:
        return ()

    def teacher(self, frames: int, config: SimConfig) -> tuple[Step, ...]:
        """Step 1 carries the end round the loop's circle at LIFT_M and sets it down; step 2
        takes it again and pulls it PULL_M on along the direction it was set down in."""
        if frames < 5:
            raise ValueError(f"Expected at least 5 demonstration frames, got {frames}.")
        # The first waypoint of a step is where its grasp is: the rope is as observed there.
        end = config.rope.segments
        grasped = self.training_state.nodes(config.rope.length_m, end)[end]
        angles = np.radians(np.linspace(LOOP_START_DEG, LOOP_END_DEG, frames - 2))
        circle = np.column_stack(
            [
                LOOP_CENTRE[0] + LOOP_RADIUS_M * np.cos(angles),
                LOOP_CENTRE[1] + LOOP_RADIUS_M * np.sin(angles),
                np.full(len(angles), LIFT_M),
            ]
        )
        loop = np.vstack([grasped, circle, [*circle[-1, :2], PLACE_M]])
        heading = np.arctan2(np.diff(circle[-2:, 1]), np.diff(circle[-2:, 0]))[0]
        along = np.array([np.cos(heading), np.sin(heading)])
        pull_t = np.linspace(0.0, 1.0, frames - 2)[:, None]
        pull = np.column_stack(
            [loop[-1, :2] + pull_t * PULL_M * along, np.full(frames - 2, PULL_LIFT_M)]
        )
        pull = np.vstack([loop[-1], pull, [*pull[-1, :2], PLACE_M]])
        zeros = np.zeros(frames)
        return (
            Step(
                grasps=(Grasp("root", 0, 0.0, rigid=True), Grasp("free", end, 0.0)),
                motions=(Motion("free", loop, zeros),),
            ),
            Step(
                releases=("free",),
                grasps=(Grasp("free", end, 0.0),),
                motions=(Motion("free", pull, zeros),),
            ),
        )

    def reward(self, values: Mapping[str, Any]) -> float:
        """The Gymnasium environments' reward at a trial's end: REWARD_PENALTY for a loop,
        minus REWARD_PENALTY for an overstretching plan and again for a severed rope;
        minus FAILED_PENALTY where the trial failed (a status other than ok)."""
        if values.get("looped") is None or values.get("status", Status.OK) != Status.OK:
            return -FAILED_PENALTY
        penalties = bool(values.get("overstretched")) + bool(values.get("severed"))
        return REWARD_PENALTY * (bool(values["looped"]) - penalties)

    def score(self, result: TrialResult) -> Scores:
        trial = result.trial
        rope = trial.simulation.rope
        planned = []
        grasp_nodes = []
        for plan, observed in zip(result.plans, result.observed, strict=False):
            motion = plan.motions[0]
            node = next((g.node for g in plan.grasps if g.arm == motion.arm), None)
            grasp_nodes.append("" if node is None else str(node))
            nodes = observed.nodes
            start = motion.waypoints[0] if node is None else nodes[node]
            planned.append(gripper_distance_3d(nodes[0], start, np.asarray(motion.waypoints)))
        distance = max(planned) if planned else float("nan")
        values: dict[str, Any] = dict(
            max_gripper_distance_m=distance,
            overstretched=bool(planned) and rope.is_overstretched(distance),
            grasp_nodes=",".join(grasp_nodes),
        )
        execution = result.execution
        if execution is None:
            return Scores({**values, "steps_completed": 0})
        # The run stopped in its last step if it failed or severed there; else each performed
        # step ran to its end.
        performed = len(execution.step_records)
        ended_early = execution.status != Status.OK or execution.severed
        completed = max(performed - ended_early, 0)
        values.update(
            steps_completed=completed,
            max_executed_distance_m=execution.max_executed_distance_m,
            severed=bool(execution.severed),
            severed_step=execution.severed_step if execution.severed else None,
        )
        if execution.status != Status.OK:
            return Scores(values)
        final = execution.final_nodes
        try:
            crossings = crossings_from_above(final)
            framed = to_root_frame(final, trial.state.root_pose)
            values.update(
                crossings=len(crossings),
                distortion_m2=shape_distortion(
                    result.demonstration.final_nodes,
                    framed,
                    replace(trial.measure, rotation_starts=1),
                ),
            )
            values["knot"] = knot = knot_type(final)
        except Exception as failure:  # noqa: BLE001 - the measurements so far are kept
            return Scores(values, f"loop check: {error_message(failure)}")
        values["looped"] = bool(
            completed == len(result.demonstration.steps)
            and len(crossings) == 1
            and crossings[0][2]
            and knot == "unknot"
        )
        return Scores(values)


LOOP = register_task(Loop())
