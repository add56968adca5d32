"""CPD methods: `cpd` and `tsm-cpd`, non-rigid Coherent Point Drift in place of TPS-RPM.

- `cpd` is the analogue of `tps-rpm`: the gripper poses are carried through CPD's
  displacement field z -> z + v(z) and its Jacobian (Eq. 8-9 with f = id + v,
  `tsmrpm.cpd_transfer`); the grasp is the observed point nearest the first warped
  waypoint.
- `tsm-cpd` is the analogue of `tsm-rpm`: the training tangents are mapped through CPD's
  correspondence (Eq. 11-13, `tsmrpm.tsm_transfer` with a `tsmrpm.CPDConfig`)
  and integrated along the rope of known length, so it grasps a rope node.

Set beside `tps-rpm` and `tsm-rpm`, the four rows separate what the registration does from
what the tangent mapping does.

The shared registration. `tsmrpm_bench.methods.make_plans` uses a method's request only
as a dictionary key (equal requests, one registration per state) and calls its
``register(demonstration, observation)``; it never looks inside. So these methods declare a
request of their own kind, `CPDRequest` (frozen, keyed by its `CPDConfig`), rather
than registering inside `plan`: `cpd` and `tsm-cpd` with equal settings share one CPD
registration per state, their `registration_s` count it as the built-ins count theirs, and a
CPD request never equals a TPS-RPM `RegistrationRequest`, so
nothing is shared across the two registrations. Nothing in the harness changes for it. As
for `tsm-rpm`, the shared registration is the observed cloud's: where the known length
resamples a noisy or sparse cloud, `tsm-cpd` registers the resampled rope anew (with the same
`CPDConfig`), which its `registration_s` then includes.

The methods plan with their own `config` (a `CPDConfig`, CPD's defaults, which
``[methods.cpd]`` may change); they have no `rpm` field, so the run's ``[registration]``
settings, which are TPS-RPM's, do not reach them. This module is a plug-in like any a
user writes: it registers both methods on import and is found through the package's entry
point in the group ``tsmrpm_bench.methods``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from tsmrpm_bench.methods import (
    MethodDefaults,
    register_method,
    tangent_plan,
    traced,
    unless_traced,
    warped_plan,
)
from tsmrpm_bench.records import Demonstration, DemoStep, Observation, Plan

from tsmrpm import CPDConfig, CPDRegistration, cpd, cpd_transfer, tsm_transfer


@dataclass(frozen=True)
class CPDRequest:
    """Non-rigid CPD of a demonstration step's first frame onto the observed points, in the
    observation's dimensions.

    Equal requests are one registration, as `RegistrationRequest`.
    """

    config: CPDConfig = CPDConfig()

    def register(self, step: DemoStep, observation: Observation) -> CPDRegistration:
        return cpd(step.nodes[0, :, : observation.dim], observation.points, self.config)


@dataclass(frozen=True)
class Cpd(MethodDefaults):
    """CPD trajectory transfer (Eq. 8-9 through z -> z + v(z)): the gripper poses warped by
    the registration; the grasp is the observed point nearest the first warped waypoint."""

    name: str = "cpd"
    label: str = "CPD"
    config: CPDConfig = CPDConfig()

    def registration(self) -> CPDRequest:
        return CPDRequest(self.config)

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: CPDRegistration | None,
    ) -> Plan:
        demo_step = demonstration.steps[step]
        transfer = cpd_transfer(
            demo_step.nodes[0, :, : observation.dim],
            observation.points,
            demo_step.tcp_positions[0],
            demo_step.tcp_rotations[0],
            config=self.config,
            registration=registration,
        )
        assert transfer.rotations is not None  # rotations in, rotations out
        return warped_plan(demo_step, observation, transfer.positions, transfer.rotations)


@dataclass(frozen=True)
class TsmCpd(MethodDefaults):
    """TSM through CPD's correspondence (Eq. 11-13): training tangents mapped onto the
    observed rope, taken as the rope of known length, the grasp a rope node by Eq. (11), the
    path integrated along the rope (Eq. 12). `tsm-rpm` with CPD in place of TPS-RPM."""

    name: str = "tsm-cpd"
    label: str = "TSM-CPD"
    config: CPDConfig = CPDConfig()
    plans_on_traced_rope: ClassVar[bool] = True

    def registration(self) -> CPDRequest:
        return CPDRequest(self.config)

    def registration_for(self, observation: Observation) -> CPDRequest | None:
        return unless_traced(self.registration(), observation)

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: CPDRegistration | None,
    ) -> Plan:
        demo_step = demonstration.steps[step]
        transfer = tsm_transfer(
            demo_step.nodes[:, :, : observation.dim],
            traced(observation),
            demo_step.grasp_index,
            config=self.config,
            registration=registration,
            rope_length=observation.rope_length_m,
        )
        return tangent_plan(demo_step, observation, transfer, "rope")


CPD = register_method(Cpd())
TSM_CPD = register_method(TsmCpd())
