"""A task of two steps from outside the package, with a score column of its own: straighten
the rope, then let go of the free end, grasp the middle and pull it 6 cm to the side. Its test
states are sampled from the run's seed rather than taken from the paper's grid."""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from tsmrpm_bench.grid import TRAINING_STATE, RopeState
from tsmrpm_bench.records import Column, Scores, Status
from tsmrpm_bench.sim.records import Grasp, Motion, Step
from tsmrpm_bench.tasks import (
    RopeTask,
    SampledStates,
    Straighten,
    register_task,
    to_root_frame,
)

MIDDLE = 10
PULL_M = 0.06


@dataclass(frozen=True)
class PullMiddle(RopeTask):
    name: str = "pull-middle"
    training_state: RopeState = TRAINING_STATE
    states_sampled: int = 3

    scores: ClassVar[tuple[Column, ...]] = (
        Column(
            "middle_error_m",
            "float",
            "distance of the final middle node from the demonstration's, in the root's frame (m)",
            summary="spread",
            label="middle error",
            scale=1e3,
            unit="mm",
            digits=1,
        ),
        Column("severed", "bool", "True when the rope severed", summary="rate"),
        Column("steps_done", "int", "steps executed"),
    )

    def states(self, grid, seed):
        return SampledStates(self.states_sampled, seed, self.sample)

    def sample(self, rng: np.random.Generator) -> RopeState:
        x, y = rng.uniform(-0.05, 0.05, 2)
        return RopeState(float(x), float(y), float(rng.uniform(-15, 15)), 0.2, 90.0)

    def teacher(self, frames, config):
        (straighten,) = Straighten(training_state=self.training_state).teacher(frames, config)
        spacing = config.rope.segment_length_m
        start = np.array([MIDDLE * spacing, 0.0])
        t = np.linspace(0.0, 1.0, 5)[:, None]
        waypoints = start + t * np.array([0.0, PULL_M])
        pull = Step(
            releases=("free",),
            grasps=(Grasp("free", MIDDLE, np.pi / 2),),
            motions=(Motion("free", waypoints, np.full(len(waypoints), np.pi / 2)),),
        )
        return (straighten, pull)

    def score(self, result):
        execution = result.execution
        if execution is None:
            return Scores({})
        values = {"severed": bool(execution.severed), "steps_done": len(execution.step_records)}
        if execution.status == Status.OK:
            final = to_root_frame(execution.final_nodes, result.trial.state.root_pose)
            shown = result.demonstration.final_nodes
            values["middle_error_m"] = float(np.linalg.norm(final[MIDDLE, :2] - shown[MIDDLE, :2]))
        return Scores(values)


register_task(PullMiddle())
