"""A method that plans to grasp the root, which the root arm holds: TPS-RPM with its free
arm's grasp moved to observed point 0 (the plan the sweep must not send to the robot)."""

from dataclasses import dataclass, replace

from tsmrpm_bench.methods import TpsRpm, register_method
from tsmrpm_bench.records import Plan


@dataclass(frozen=True)
class RootGraspTpsRpm(TpsRpm):
    name: str = "tps-rpm-root-grasp"
    label: str = "TPS-RPM (grasping the root)"

    def plan(self, demonstration, step, observation, registration) -> Plan:
        plan = super().plan(demonstration, step, observation, registration)
        grasps = tuple(
            replace(grasp, index=0, on="points") if grasp.arm == "free" else grasp
            for grasp in plan.grasps
        )
        return replace(plan, grasps=grasps)


ROOT_GRASP = register_method(RootGraspTpsRpm())
