"""Running `tsmrpm-bench run` as a user does: a subprocess from the repository's root."""

import os
import signal
import subprocess
import sys
import time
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


def data_lines(path: Path) -> int:
    """Rows written to a CSV so far (its lines after the header)."""
    if not path.exists():
        return 0
    return max(path.read_bytes().count(b"\n") - 1, 0)


def run_killed_after_rows(*args: str, rows: int = 2, out: Path) -> int:
    """Start `tsmrpm-bench run ARGS`, SIGKILL it with its process group (its workers too)
    once `out`/rows.csv holds `rows` rows; returns the process's exit status."""
    process = subprocess.Popen(
        bench_command(*args),
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill reaches the workers too
    )
    try:
        deadline = time.monotonic() + 300
        while data_lines(out / "rows.csv") < rows and process.poll() is None:
            assert time.monotonic() < deadline, f"no {rows} rows within 300 s"
            time.sleep(0.05)
        assert process.poll() is None, "the run finished before it could be killed"
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=60)
    return process.returncode


CRASHING_TRIAL = 1500


@dataclass(frozen=True)
class CrashingRunner(TrialRunner):
    """The sweep's trial runner, except that the worker process dies on CRASHING_TRIAL as it
    would on a segfault in the physics."""

    def __call__(self, trial_id: int) -> list:
        if trial_id == CRASHING_TRIAL:
            os._exit(139)
        return super().__call__(trial_id)
