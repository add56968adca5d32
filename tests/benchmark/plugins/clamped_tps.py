"""A method from outside the package, as a user writes one: TPS-RPM whose waypoints are
pulled back to within the rope's reach of the root (a plug-in found through [run] plugins)."""

from dataclasses import dataclass

import numpy as np
from tsmrpm_bench.methods import Plan, TpsRpm, register_method


@dataclass(frozen=True)
class ClampedTpsRpm(TpsRpm):
    name: str = "tps-rpm-clamped"
    reach: float = 0.99  # of the rope's length

    def plan(self, demonstration, observation, registration, config) -> Plan:
        plan = super().plan(demonstration, observation, registration, config)
        root = observation.points[0]
        offsets = plan.waypoints[:, :2] - root
        distance = np.linalg.norm(offsets, axis=1)
        limit = self.reach * observation.rope_length_m
        scale = np.minimum(1.0, limit / np.maximum(distance, 1e-12))
        waypoints = plan.waypoints.copy()
        waypoints[:, :2] = root + offsets * scale[:, None]
        return Plan(plan.grasp_index, waypoints, plan.yaws)


CLAMPED = register_method(ClampedTpsRpm())
