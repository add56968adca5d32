"""The trial path's timing: a registration's time is the registration's, not its first call's
loading (or, on a new machine, compiling) of the compiled kernels."""

import dataclasses
import time
from dataclasses import dataclass

from tsmrpm_bench.config import load_config
from tsmrpm_bench.methods import RegistrationRequest, TpsRpm, register_method
from tsmrpm_bench.records import TIMING_COLUMNS, Demonstration
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.trial import run_trial

from tests.benchmark.runs import SMOKE

FIRST_CALL_S = 2.0
REGISTERED: list[RegistrationRequest] = []  # each registration of the method below


@dataclass(frozen=True)
class _FirstCallSlowRequest(RegistrationRequest):
    def register(self, step, observation):
        REGISTERED.append(self)
        if len(REGISTERED) == 1:
            time.sleep(FIRST_CALL_S)  # as a compiled kernel's first call in a process
        return super().register(step, observation)


@dataclass(frozen=True)
class _FirstCallSlow(TpsRpm):
    name: str = "tps-rpm-first-call-slow"

    def registration(self):
        return _FirstCallSlowRequest(self.rpm)


register_method(_FirstCallSlow())


def test_a_registration_is_timed_without_its_first_call_in_a_process(smoke_run):
    config = dataclasses.replace(load_config(SMOKE), methods=("tps-rpm-first-call-slow",))
    demo = Demonstration.load(smoke_run[0] / "demos" / "straighten.npz")[0]
    trial = config.trial(2121)

    with Scene(config.simulation) as scene:
        first, again = (run_trial(trial, demo, scene)[0].row for _ in range(2))

    # The first planning in the process is untimed and then done again, timed; a second
    # planning of the state is done once.
    assert len(REGISTERED) == 3
    assert first.status == "ok" and first.registration_s < FIRST_CALL_S / 2
    assert first.wall_s < FIRST_CALL_S / 2
    assert list(first) == list(again)
    for column in first:
        if column not in TIMING_COLUMNS:
            assert first[column] == again[column], column
