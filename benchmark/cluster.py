"""The sweep on a Dask cluster: a local one of worker processes, or one at an address.

The sweep runs on Dask's `concurrent.futures` executor (`Client.get_executor()`), so its code
path is the one the local process pool takes: the same picklable trial runner, which builds
its scene once per worker process, the same rows on disk as each state finishes, and the same
recovery when a worker dies. Dask's scheduler reports a worker that died while it held a
state (running it, or queued on it) as `KilledWorker` on that state's future, once the state
has been held by more dying workers than its `allowed-failures`; the local cluster allows
none, so a lost worker costs only the states it held, as in the process pool.

`distributed` is an optional dependency (the `dask` extra); nothing here imports it before
`dask_executor` is entered.
"""

from __future__ import annotations

import concurrent.futures
import logging
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from importlib import metadata

from tsmrpm_bench.errors import UserError

INSTALL_HINT = (
    "--executor dask needs Dask's distributed scheduler, which is not installed: "
    "pip install 'tsmrpm[bench,dask]' (or pip install 'dask[distributed]')"
)
# The packages whose versions make rows differ (with the engines'): a worker must have the
# client's.
_PINNED = ("tsmrpm", "numpy", "scipy")


class ClusterError(UserError, RuntimeError):
    """The Dask cluster cannot run the sweep: not installed, not reachable, no workers, or
    workers whose packages differ from this process's."""


@dataclass(frozen=True)
class DaskExecutor:
    """What `run_sweep` needs of a cluster: executors on it, the number of worker
    threads to keep busy, and which exceptions mean that a worker died.

    Attributes
    ----------
    make : callable
        ``make(workers)`` returns a `concurrent.futures.Executor` on the cluster (the
        argument is ignored: the cluster has the workers it has).
    workers : int
        Worker threads of the cluster when it was entered.
    worker_lost : callable
        ``worker_lost(error)`` is true for the error of a state whose worker died.
    info : dict
        What run.json records of the cluster.
    """

    make: Callable[[int], Executor]
    workers: int
    worker_lost: Callable[[BaseException], bool]
    info: dict


@contextmanager
def dask_executor(
    workers: int, address: str | None = None, timeout_s: float = 30.0
) -> Iterator[DaskExecutor]:
    """A Dask cluster for the sweep, closed on every way out of the block.

    Parameters
    ----------
    workers : int
        Without `address`: the local cluster's worker processes (one thread each, bound to
        loopback, no dashboard). With `address`: ignored.
    address : str, optional
        A running scheduler's address ("tcp://host:8786") to connect to.
    timeout_s : float
        How long to wait for the scheduler to answer, and then for its first worker.

    Raises
    ------
    ClusterError
        `distributed` is missing, nothing answers at `address` in time, the cluster has no
        worker in time, or its workers' packages differ from this process's.
    """
    try:
        import distributed
    except ImportError:
        raise ClusterError(INSTALL_HINT) from None
    with ExitStack() as stack:
        if address is None:
            cluster = stack.enter_context(
                distributed.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.CRITICAL,
                    # No dashboard; its HTTP server (health checks) on a free loopback port.
                    scheduler_kwargs={
                        "allowed_failures": 0,
                        "dashboard": False,
                        "dashboard_address": "127.0.0.1:0",
                    },
                )
            )
            client = stack.enter_context(distributed.Client(cluster, set_as_default=False))
            info = {
                "kind": "dask",
                "scheduler": "local",
                "address": cluster.scheduler_address,
                "workers": workers,
            }
        else:
            client = stack.enter_context(_connect(distributed, address, timeout_s))
            info = {"kind": "dask", "scheduler": address, "address": address}
        threads = _check_workers(client, address, timeout_s)
        info["worker_threads"] = threads
        yield DaskExecutor(
            make=lambda _workers: client.get_executor(pure=False),
            workers=threads,
            worker_lost=_killed_worker(distributed),
            info=info,
        )


def _connect(distributed, address: str, timeout_s: float):
    try:
        return distributed.Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise ClusterError(
            f"no Dask scheduler answered at {address} within {timeout_s:g} s ({error}); "
            "start one with `dask scheduler` (and workers with `dask worker ADDRESS`), or "
            "leave out --scheduler to run on a local cluster."
        ) from None


def _check_workers(client, address: str | None, timeout_s: float) -> int:
    """Wait for a worker; check that every worker has this process's packages. Returns the
    cluster's worker threads."""
    where = "the local cluster" if address is None else f"the Dask cluster at {address}"
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError:
        raise ClusterError(f"{where} has no workers after {timeout_s:g} s") from None
    try:
        found = client.run(package_versions)
    except ImportError as error:
        raise ClusterError(
            f"the workers of {where} cannot import the benchmark ({error}); install "
            "tsmrpm with its bench extra on every worker"
        ) from None
    here = package_versions()
    for worker, versions in sorted(found.items()):
        if versions != here:
            raise ClusterError(
                f"worker {worker} of {where} has {versions}, this process {here}; rows "
                "would differ: install the same versions on every worker"
            )
    return sum(client.nthreads().values())


def package_versions() -> dict[str, str]:
    """The versions of the packages rows depend on, in this process."""
    from tsmrpm_bench.engines import packages

    versions = {}
    for package in (*_PINNED, *packages()):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def _killed_worker(distributed) -> Callable[[BaseException], bool]:
    def worker_lost(error: BaseException) -> bool:
        if isinstance(error, concurrent.futures.CancelledError):
            raise ClusterError(
                "the Dask cluster cancelled a trial: its scheduler went away or restarted. "
                "Finished trials are saved; run again with --resume."
            )
        return isinstance(error, distributed.KilledWorker)

    return worker_lost
