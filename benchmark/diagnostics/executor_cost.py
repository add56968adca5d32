"""What the sweep's executor itself costs per state: the local process pool against Dask.

The sweep's own path (`sweep._run_all`: submit the runner, run it in a worker, return the
rows, log them to rows.csv) runs states whose runner returns their rows without simulating
(`NullRunner`). The cost of 220 such states less that of 20, over 200, is the
executor's own cost per state: in wall time, and in CPU of this process and of its children
(the workers, counted once they have exited), with one worker. Medians of `rounds`.

    python -m tsmrpm_bench.diagnostics.executor_cost [--rounds 3]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import tempfile
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

from tsmrpm_bench import configs
from tsmrpm_bench.config import BenchConfig, load_config
from tsmrpm_bench.records import Row
from tsmrpm_bench.run_folder import RunFolder
from tsmrpm_bench.sweep import _run_all, pool_broke, process_pool
from tsmrpm_bench.tasks import TASKS, columns_of, identity

FEW, MANY = 20, 220


@dataclass(frozen=True)
class NullRunner:
    """The rows a state would give, every cell but the state's own left empty."""

    config: BenchConfig

    def __call__(self, trial_id: int) -> list[Row]:
        columns = columns_of(TASKS.get(self.config.task), type(self.config.observation))
        base = identity(self.config.trial(trial_id))
        return [Row(columns, **base, method=method) for method in self.config.methods]


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def sweep_cost(config: BenchConfig, states: int, executor: str) -> tuple[float, float]:
    """Wall and CPU seconds of the sweep of `states` null states on one worker of `executor`
    ("process" or "dask"), the cluster's start and close included."""
    from tsmrpm_bench.cluster import dask_executor

    cpu, wall = _cpu_s(), time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        context = dask_executor(1) if executor == "dask" else nullcontext()
        with context as cluster:
            columns = [c.name for c in columns_of(TASKS.get(config.task), type(config.observation))]
            log = RunFolder(Path(folder)).row_log(columns)
            make = cluster.make if cluster else process_pool
            lost = cluster.worker_lost if cluster else pool_broke
            _run_all(list(range(states)), config, NullRunner(config), 1, make, lost, log, None)
            log.close()
    return time.perf_counter() - wall, _cpu_s() - cpu


def measure(rounds: int) -> dict[str, dict[str, float]]:
    """Per executor, the median own cost per state (ms): {"wall_ms": .., "cpu_ms": ..}."""
    config = load_config(configs.resolve("paper"))
    figures = {}
    for executor in ("process", "dask"):
        walls, cpus = [], []
        for _ in range(rounds):
            few_wall, few_cpu = sweep_cost(config, FEW, executor)
            many_wall, many_cpu = sweep_cost(config, MANY, executor)
            walls.append((many_wall - few_wall) / (MANY - FEW) * 1e3)
            cpus.append((many_cpu - few_cpu) / (MANY - FEW) * 1e3)
        figures[executor] = {"wall_ms": statistics.median(walls), "cpu_ms": statistics.median(cpus)}
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    for executor, figures in measure(args.rounds).items():
        print(
            f"{executor}: {figures['cpu_ms']:.1f} ms of CPU and {figures['wall_ms']:.1f} ms of "
            "wall time per state (one worker)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
