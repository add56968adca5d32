"""A method from outside the package, as a user writes one: TPS-RPM whose waypoints are
pulled back to within the rope's reach of the root (a plug-in found through [run] plugins)."""

from dataclasses import dataclass, replace

import numpy as np
from tsmrpm_bench.methods import TpsRpm, register_method
from tsmrpm_bench.records import Plan


@dataclass(frozen=True)
class ClampedTpsRpm(TpsRpm):
    name: str = "tps-rpm-clamped"
    label: str = "TPS-RPM (clamped)"
    reach: float = 0.99  # of the rope's length

    def plan(self, demonstration, step, observation, registration) -> Plan:
        plan = super().plan(demonstration, step, observation, registration)
        root = observation.points[0]
        motion = plan.motions[0]
        offsets = motion.waypoints[:, :2] - root
        distance = np.linalg.norm(offsets, axis=1)
        limit = self.reach * observation.rope_length_m
        scale = np.minimum(1.0, limit / np.maximum(distance, 1e-12))
        waypoints = motion.waypoints.copy()
        waypoints[:, :2] = root + offsets * scale[:, None]
        motions = (replace(motion, waypoints=waypoints), *plan.motions[1:])
        return replace(plan, motions=motions)


CLAMPED = register_method(ClampedTpsRpm())
