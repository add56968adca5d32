"""Running `tsmrpm-bench run` as a user does: a subprocess from the repository's root."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "smoke.toml"


def bench_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "tsmrpm_bench.cli", "run", *args]


def bench(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        bench_command(*args), cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


CRASHING_TRIAL = 1500


def run_or_die(trial_id: int) -> list[dict]:
    """The sweep's worker task, except that the worker process dies on CRASHING_TRIAL as it
    would on a segfault in the physics."""
    import os

    from tsmrpm_bench.sweep import _run_in_worker

    if trial_id == CRASHING_TRIAL:
        os._exit(139)
    return _run_in_worker(trial_id)
