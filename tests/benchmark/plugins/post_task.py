"""A task from outside the package: straighten the rope with a post standing 12 cm to the
root's right (it takes fixtures, a teacher and a metric, as a knot-tying task would): the
paper's scores, with its own shape distortion."""

from dataclasses import dataclass

import numpy as np
from tsmrpm_bench.grid import TRAINING_STATE, RopeState
from tsmrpm_bench.sim.records import Cylinder
from tsmrpm_bench.tasks import PaperScores, RopeTask, Straighten, register_task


@dataclass(frozen=True)
class StraightenBesidePost(PaperScores, RopeTask):
    name: str = "straighten-beside-post"
    training_state: RopeState = TRAINING_STATE

    def fixtures(self, nodes, config):
        x, y = nodes[0] + np.array([0.0, -0.12])
        return (Cylinder(float(x), float(y), 0.015, 0.08),)

    def teacher(self, frames, config):
        return Straighten().teacher(frames, config)

    def distortion(self, demonstrated, final, config):
        """The largest node distance between the shapes (m): a metric other than Eq. (1)."""
        return float(np.linalg.norm(demonstrated[:, :2] - final[:, :2], axis=1).max())


register_task(StraightenBesidePost())
