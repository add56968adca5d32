"""An observation model from outside the package: the rope's nodes as a miscalibrated sensor
sees them, every node but the root shifted by `bias_m` along the world's x (a calibration
error), which a config names by `[observation] model = "biased-nodes"` and sweeps as any
setting."""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from tsmrpm_bench.records import (
    Column,
    Observation,
    ObservationDefaults,
    Observed,
    register_observation,
)


@dataclass(frozen=True)
class BiasedNodes(ObservationDefaults):
    bias_m: float = 0.0

    name: ClassVar[str] = "biased-nodes"
    columns: ClassVar[tuple[Column, ...]] = (
        Column("bias_m", "float", "the sensor's calibration error along x (m)"),
    )
    measured: ClassVar[tuple[Column, ...]] = (
        Column("bias_seen_m", "float", "the mean shift of the observed nodes (m)", "spread"),
    )

    def __post_init__(self):
        if not 0.0 <= self.bias_m <= 0.05:
            raise ValueError(f"Expected `bias_m` in [0, 0.05] m, got {self.bias_m}.")

    def observe(self, nodes, rng, rope_length_m, root_pose) -> Observed:
        seen = np.array(nodes, dtype=float)
        seen[1:, 0] += self.bias_m
        observation = Observation(seen, rope_length_m, root_pose)
        shift = float(np.mean(seen[1:, 0] - nodes[1:, 0]))
        return Observed(observation, np.arange(len(nodes)), nodes, {"bias_seen_m": shift})


register_observation(BiasedNodes)
