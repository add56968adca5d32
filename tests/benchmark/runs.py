"""Running `tsmrpm-bench run` as a user does: a subprocess from the repository's root."""

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from tsmrpm_bench.trial import TrialRunner

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "smoke.toml"


def bench_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "tsmrpm_bench.cli", "run", *args]


def bench(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        bench_command(*args), cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


CRASHING_TRIAL = 1500


@dataclass(frozen=True)
class CrashingRunner(TrialRunner):
    """The sweep's trial runner, except that the worker process dies on CRASHING_TRIAL as it
    would on a segfault in the physics."""

    def __call__(self, trial_id: int) -> list:
        if trial_id == CRASHING_TRIAL:
            os._exit(139)
        return super().__call__(trial_id)
