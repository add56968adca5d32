"""The sweep on Dask: a real LocalCluster of worker processes, real trials, real files.

The rows are checked against the smoke run of the local process pool (the session fixture).
"""

import json
import os
import shutil
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from tsmrpm_bench.cluster import dask_executor
from tsmrpm_bench.config import load_config
from tsmrpm_bench.sweep import run_sweep
from tsmrpm_bench.trial import TrialRunner

from tests.benchmark.runs import (
    CRASHING_TRIAL,
    REPO,
    SMOKE,
    CrashingRunner,
    bench,
    data_lines,
    run_killed_after_rows,
)
from tests.benchmark.test_sweep import (
    METHODS,
    assert_only_the_crashing_state_died,
    by_key,
    key,
    read_csv,
    without_timing,
)


@pytest.fixture(scope="module")
def smoke_rows(smoke_run):
    """The local pool's rows of the smoke run, without the timing columns, by (trial, method)."""
    return by_key(read_csv(smoke_run[0] / "trials.csv")[1])


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of 2 worker processes, shared by the in-process tests."""
    with dask_executor(2) as executor:
        yield executor


def with_demos(smoke_run, tmp_path) -> Path:
    """An empty output folder holding the smoke run's demonstration."""
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")
    return out


def test_a_local_cluster_of_2_workers_gives_the_local_pool_s_rows(tmp_path, smoke_rows):
    ids = (11, 1500, 4001, 7000)
    out = tmp_path / "out"

    result = bench(
        "--config", str(SMOKE), "--out", str(out), "--executor", "dask", "--workers", "2",
        "--trials", ",".join(map(str, ids)),
    )  # fmt: skip

    assert result.returncode == 0, result.stderr
    assert "Dask cluster local (2 worker threads)" in result.stdout
    assert "4/4 trials" in result.stderr and "ETA" in result.stderr
    assert "Traceback" not in result.stderr
    rows = by_key(read_csv(out / "trials.csv")[1])
    assert list(rows) == [(t, m) for t in ids for m in METHODS]
    for row_key, row in rows.items():
        assert row == smoke_rows[row_key], row_key
    executor = json.loads((out / "run.json").read_text())["executor"]
    assert executor["address"].startswith("tcp://127.0.0.1:")
    assert executor == {
        "kind": "dask", "scheduler": "local", "address": executor["address"], "workers": 2,
        "worker_threads": 2,
    }  # fmt: skip


def test_a_run_connects_to_a_running_scheduler(cluster, tmp_path, smoke_rows):
    ids = (3000, 5555)
    address = cluster.info["address"]
    out = tmp_path / "out"

    result = bench(
        "--config", str(SMOKE), "--out", str(out), "--executor", "dask", "--scheduler",
        address, "--trials", ",".join(map(str, ids)),
    )  # fmt: skip

    assert result.returncode == 0, result.stderr
    assert f"Dask cluster at {address} (2 worker threads)" in result.stdout
    rows = by_key(read_csv(out / "trials.csv")[1])
    assert list(rows) == [(t, m) for t in ids for m in METHODS]
    for row_key, row in rows.items():
        assert row == smoke_rows[row_key], row_key
    executor = json.loads((out / "run.json").read_text())["executor"]
    assert executor["scheduler"] == address and executor["worker_threads"] == 2


def test_a_dask_run_killed_with_sigkill_resumes_on_dask_to_the_same_rows(tmp_path, smoke_rows):
    ids = (234, 517, 1111, 2121, 4444, 6222)
    out = tmp_path / "out"
    args = ["--config", str(SMOKE), "--out", str(out), "--trials", ",".join(map(str, ids))]
    args += ["--executor", "dask", "--workers", "2"]
    run_killed_after_rows(*args, out=out)
    killed_at = data_lines(out / "rows.csv")
    assert 2 <= killed_at < len(ids) * len(METHODS)

    result = bench(*args, "--resume")

    assert result.returncode == 0, result.stderr
    info = json.loads((out / "run.json").read_text())
    assert info["trials_already_done"] >= 1
    assert info["trials_already_done"] + info["trials_run"] == len(ids)
    rows = read_csv(out / "trials.csv")[1]
    assert [key(row) for row in rows] == [(t, m) for t in ids for m in METHODS]
    for row in rows:
        assert without_timing(row) == smoke_rows[key(row)], key(row)
    logged = [key(row) for row in read_csv(out / "rows.csv")[1]]
    assert len(logged) == len(set(logged)) == len(ids) * len(METHODS)


def test_a_scheduler_address_where_nothing_listens_fails_with_a_clear_message(tmp_path):
    with socket.socket() as probe:  # a loopback port that was free a moment ago
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"

    result = bench(
        "--config", str(SMOKE), "--out", str(tmp_path / "out"), "--executor", "dask",
        "--scheduler", address, "--scheduler-timeout", "2", "--limit", "1",
        timeout=120,
    )  # fmt: skip

    assert result.returncode == 2
    assert f"tsmrpm-bench: error: no Dask scheduler answered at {address}" in result.stderr
    assert "dask scheduler" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out" / "rows.csv").exists()


def test_a_scheduler_address_needs_the_dask_executor(tmp_path):
    result = bench("--config", str(SMOKE), "--out", str(tmp_path), "--scheduler", "tcp://x:1")

    assert result.returncode == 2
    assert "--scheduler needs --executor dask" in result.stderr


def test_without_distributed_the_dask_executor_says_how_to_install_it(tmp_path):
    # The interpreter as it would be without the dask extra: `import distributed` fails.
    code = (
        "import sys; sys.modules['distributed'] = None\n"
        "from tsmrpm_bench.cli import main\n"
        f"raise SystemExit(main(['run', '--config', 'smoke', '--out', {str(tmp_path)!r}, "
        "'--executor', 'dask', '--limit', '1']))"
    )

    result = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )

    assert result.returncode == 2
    assert "pip install 'tsmrpm[bench,dask]'" in result.stderr
    assert "Traceback" not in result.stderr


def crashing(cluster):
    """Executors on `cluster` whose workers die on CRASHING_TRIAL."""

    def make(workers):
        executor = cluster.make(workers)
        submit = executor.submit
        executor.submit = lambda runner, *args: submit(
            CrashingRunner(runner.config, runner.demonstration), *args
        )
        return executor

    return make


def test_a_dask_worker_that_dies_costs_only_its_trial(cluster, smoke_run, smoke_rows, tmp_path):
    ids = [11, CRASHING_TRIAL, 4001]
    out = with_demos(smoke_run, tmp_path)

    info = run_sweep(
        load_config(SMOKE), out, ids, cluster.workers,
        executor_factory=crashing(cluster), worker_lost=cluster.worker_lost,
    )  # fmt: skip

    assert_only_the_crashing_state_died(out, ids, info, smoke_rows)


@dataclass(frozen=True)
class SceneLoggingRunner(TrialRunner):
    """The sweep's trial runner, noting in `log` which process ran a state in which scene."""

    log: str = ""

    def __call__(self, trial_id: int) -> list:
        rows = super().__call__(trial_id)
        scene = self._scene(self.config.trial(trial_id))
        with open(self.log, "a") as file:
            file.write(f"{os.getpid()} {id(scene)}\n")
        return rows


def test_each_dask_worker_builds_its_scene_once(cluster, smoke_run, tmp_path):
    ids = [345, 800, 1900, 2600]
    out = with_demos(smoke_run, tmp_path)
    log = tmp_path / "scenes.txt"

    def make(workers):
        executor = cluster.make(workers)
        submit = executor.submit
        executor.submit = lambda runner, *args: submit(
            SceneLoggingRunner(runner.config, runner.demonstration, str(log)), *args
        )
        return executor

    info = run_sweep(
        load_config(SMOKE), out, ids, cluster.workers,
        executor_factory=make, worker_lost=cluster.worker_lost,
    )  # fmt: skip

    assert info["statuses"] == {"ok": len(ids) * len(METHODS)}
    runs = [line.split() for line in log.read_text().splitlines()]
    assert len(runs) == len(ids)
    scenes = {}
    for pid, scene in runs:
        scenes.setdefault(pid, set()).add(scene)
    assert all(len(built) == 1 for built in scenes.values()), scenes
    assert len(scenes) < len(ids)  # some process ran several states, in its one scene


def test_the_local_cluster_is_closed_when_its_block_raises():
    with pytest.raises(KeyError), dask_executor(1) as cluster:
        executor = cluster.make(1)
        pid = executor.submit(os.getpid).result()
        os.kill(pid, 0)  # the worker process is alive
        raise KeyError("a failing sweep")

    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
