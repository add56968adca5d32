"""The sweep runner: every trial of a config, in parallel, crash-safe and resumable.

Rows are appended to `OUT/rows.csv` (flushed) as each state finishes, so killing the run loses
only the states in flight, and `resume=True` runs exactly the missing ones. At the end
`OUT/trials.csv` holds every row sorted by (trial_id, method). The runner is written against
`concurrent.futures.Executor`: it submits a picklable `TrialRunner`, which builds its
scene once per process, so any executor runs it; the default is a pool of spawned processes,
and `tsmrpm_bench.cluster` gives a Dask cluster's. A worker that dies takes the states it held
with it (a process pool's: all in flight; a Dask worker's: those it was running or had
queued): nothing more is submitted until the others finish, then the lost states are rerun
one at a time, and the one that kills its worker again becomes a `worker_died` row, which a
resumed run tries again. The workers die with the main process (`workers`), the folder
is locked while the run writes it, and its metadata is written atomically (`run_folder`).
"""

from __future__ import annotations

import csv
import io
import multiprocessing
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, suppress
from datetime import UTC, datetime
from pathlib import Path

from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.errors import UserError
from tsmrpm_bench.records import Row, Status
from tsmrpm_bench.run_folder import FolderError, RowLog, RunFolder, environment, writing
from tsmrpm_bench.tasks import columns_of, identity, trial_columns
from tsmrpm_bench.trial import TrialRunner
from tsmrpm_bench.workers import exit_with_parent

_MAX_FRUITLESS_POOLS = 3


def process_pool(workers: int) -> Executor:
    """The default executor: `workers` spawned processes, each with its own PyBullet client,
    each exiting when this process ends (however it ends)."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=exit_with_parent,
    )


def pool_broke(error: BaseException) -> bool:
    """Whether `error`, from a process pool's future, says a worker process died."""
    return isinstance(error, BrokenProcessPool)


def write_states(config: BenchConfig, trial_ids: Iterable[int], out: Path) -> Path:
    """`OUT/states.csv`: trial_id, the state's columns and the settings of every trial.

    FolderError where OUT holds another config's run: a folder holds one config's files."""
    run = RunFolder(out)
    run.path.mkdir(parents=True, exist_ok=True)
    run.check_resumable(config)
    return run.write_states(_states_listing(config, trial_ids))


def _states_listing(config: BenchConfig, trial_ids: Iterable[int]) -> bytes:
    columns = ["trial_id", *trial_columns(config.task_object, type(config.observation))]
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(columns)
    for trial_id in trial_ids:
        cells = identity(config.trial(trial_id))
        writer.writerow([cells[column] for column in columns])
    return text.getvalue().encode()


class SweepInterrupted(KeyboardInterrupt):
    """The run was stopped (Ctrl-C, or `cause`) after `done` of `total` states; its run.json
    records when, and a resumed run goes on from there."""

    def __init__(self, done: int, total: int, cause: BaseException):
        super().__init__(f"interrupted after {done} of {total} states")
        self.done, self.total, self.cause = done, total, cause


class SweepError(UserError, RuntimeError):
    """The sweep cannot go on (a file it cannot write, workers that cannot run); the finished
    states are saved."""


def run_sweep(
    config: BenchConfig,
    out: Path,
    trial_ids: list[int],
    workers: int,
    resume: bool = False,
    executor_factory: Callable[[int], Executor] = process_pool,
    progress: Callable[[int, int], None] | None = None,
    worker_lost: Callable[[BaseException], bool] = pool_broke,
    executor_info: dict | None = None,
    command: list[str] | None = None,
    started: Callable[[dict], None] | None = None,
    config_file: str | None = None,
) -> dict:
    """Run every state in `trial_ids` not yet in OUT (all methods); returns run.json's data.

    `executor_factory(workers)` makes the executor (any `concurrent.futures.Executor`);
    `worker_lost(error)` tells an exception that means the worker running a state died (the
    state is rerun) from one the trial raised (which stops the sweep). `executor_info` is
    recorded in run.json as "executor", `command` and `config_file` (the config's path) as
    themselves; `started(info)` is called once run.json is written,
    before the first state. The folder is locked while the run writes it
    (`RunFolder.hold`); resuming checks that its run.json and rows are this config's.

    Raises
    ------
    FolderError
        OUT is held by another run, holds results and `resume` is false, or holds another
        config's run.
    SweepInterrupted
        On KeyboardInterrupt (or a subclass, such as the CLI's SIGTERM), once run.json
        records the interruption.
    SweepError
        A file cannot be written, or the workers cannot run.
    """
    with RunFolder(out).hold():
        return _sweep(
            config, out, trial_ids, workers, resume, executor_factory, progress, worker_lost,
            on_start=started,
            provenance={"executor": executor_info, "command": command, "config_file": config_file},
        )  # fmt: skip


def _sweep(
    config, out, trial_ids, workers, resume, executor_factory, progress, worker_lost, *,
    on_start, provenance: dict,
) -> dict:  # fmt: skip
    started = time.time()
    run = RunFolder(out)
    if run.has_rows() and not resume:
        raise FolderError(
            f"{out} already holds results ({run.rows_file.name}); pass --resume to continue "
            "that run, or choose another output folder."
        )
    previous = run.info()
    if resume:
        run.check_resumable(config)
    # A dry run's states.csv of other trials would stand beside rows it does not describe.
    run.drop_states_unless(_states_listing(config, trial_ids))
    demo = load_or_record(run.demos, config.task_object, config.demo_frames, config.simulation)
    columns = [column.name for column in columns_of(config.task_object, type(config.observation))]
    log = run.row_log(columns)  # first, so that a torn last line is gone before counting
    done = _finished_states(run.logged_rows(), config.methods)
    todo = [t for t in trial_ids if t not in done]
    kept = len(done - set(trial_ids))  # this config's trials in the folder beyond the request
    workers = max(1, min(workers, len(todo)))  # never more workers than states to run
    info = {
        "config": config.to_dict(),
        "config_id": config.fingerprint(),
        "trials_requested": len(trial_ids),
        "trials_already_done": len(trial_ids) - len(todo),
        "trials_kept_beyond_requested": kept,
        "workers": workers,
        "first_started": previous.get("first_started", previous.get("started", _now())),
        "started": _now(),
        **{key: value for key, value in provenance.items() if value},
        **environment(),
    }
    with writing(run.run_file):
        run.write_info(info)
    if on_start:
        on_start(info)
    try:
        runner = TrialRunner(config, demo)
        _run_all(todo, config, runner, workers, executor_factory, worker_lost, log, progress)
    except KeyboardInterrupt as interrupt:
        finished = len(set(trial_ids) & _finished_states(run.logged_rows(), config.methods))
        info.update(interrupted=_now(), trials_done=finished, wall_s=time.time() - started)
        with suppress(OSError):
            run.write_info(info)
        raise SweepInterrupted(finished, len(trial_ids), interrupt) from None
    finally:
        log.close()
    with writing(run.trials_file):  # every row of the folder: all of them are this config's
        rows = run.write_trials(run.logged_rows(), columns)
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    info.update(
        finished=_now(),
        wall_s=time.time() - started,
        trials_run=len(todo),
        rows=sum(statuses.values()),
        statuses=statuses,
    )
    with writing(run.run_file):
        run.write_info(info)
    return info


def _run_all(
    todo: list[int],
    config: BenchConfig,
    runner: Callable[[int], list[Row]],
    workers: int,
    executor_factory: Callable[[int], Executor],
    worker_lost: Callable[[BaseException], bool],
    log: RowLog,
    progress: Callable[[int, int], None] | None,
) -> None:
    total, finished = len(todo), 0

    def record(rows: list[Row]) -> None:
        nonlocal finished
        log.append(rows)
        finished += 1
        if progress:
            progress(finished, total)

    pending = list(reversed(todo))  # popped from the end: ascending trial ids
    suspects: list[int] = []  # states held by a worker that died: rerun one at a time
    fruitless = 0  # rounds in a row that lost a worker before finishing any state
    while pending or suspects:
        alone = bool(suspects)
        queue = suspects if alone else pending
        executor = executor_factory(1 if alone else workers)
        before = finished
        lost, why = _round(
            executor, queue, 1 if alone else 2 * workers, runner, worker_lost, record
        )
        if not lost:
            continue
        fruitless = 1 if finished > before else fruitless + 1
        if fruitless >= _MAX_FRUITLESS_POOLS:
            raise SweepError(
                f"workers died {fruitless} times in a row before finishing a state (the last "
                f"time: {why}); they cannot run here. The finished states are saved; fix the "
                "cause and run again with --resume."
            )
        if alone:  # it died again on its own: this state kills its worker
            for trial_id in lost:
                record(_crash_rows(trial_id, config))
        else:
            suspects.extend(sorted(lost, reverse=True))


def _round(executor, queue, limit, runner, worker_lost, record) -> tuple[list[int], str]:
    """Run states from the end of `queue` on `executor`, at most `limit` in flight, until it is
    empty or a worker dies; then submit nothing more and let those in flight finish (on other
    workers) or be lost too. Shuts `executor` down; returns the lost states and the error
    that lost the last of them."""
    in_flight: dict[Future, int] = {}
    lost: list[int] = []
    why = ""
    try:
        while (queue and not lost) or in_flight:
            while queue and not lost and len(in_flight) < limit:
                try:
                    future = executor.submit(runner, queue[-1])
                except Exception as error:
                    if not worker_lost(error):
                        raise
                    why = _describe(error)
                    if not in_flight:  # it broke before taking any state: blame the next one
                        lost.append(queue.pop())
                    break
                in_flight[future] = queue.pop()
            if not in_flight:
                break
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for future in done:
                trial_id = in_flight.pop(future)
                try:
                    rows = future.result()
                except Exception as error:
                    if not worker_lost(error):
                        raise
                    lost.append(trial_id)
                    why = _describe(error)
                else:
                    record(rows)
    finally:
        for future in in_flight:
            future.cancel()
        # A second Ctrl-C must not break the orderly stop; a first one that arrives while a
        # round that ended otherwise shuts down is delivered once it has, not lost.
        with _interrupts_held() as arrived:
            executor.shutdown(wait=True)
    if arrived:
        signal.raise_signal(arrived[0])
    return lost, why


@contextmanager
def _interrupts_held() -> Iterator[list[int]]:
    """SIGINT and SIGTERM held for the block (in the main thread; elsewhere as they are):
    yields the list of those that arrived meanwhile."""
    arrived: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield arrived
        return
    held = {
        number: signal.signal(number, lambda number, _frame: arrived.append(number))
        for number in _STOP_SIGNALS
    }
    try:
        yield arrived
    finally:
        for number, handler in held.items():
            signal.signal(number, handler)


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _describe(error: BaseException) -> str:
    return f"{type(error).__name__}: {error}".replace("\n", " ")


def _crash_rows(trial_id: int, config: BenchConfig) -> list[Row]:
    columns = columns_of(config.task_object, type(config.observation))
    base = identity(config.trial(trial_id))
    message = (
        "the worker process died running this state, twice (killed from outside, or by the "
        "state's physics); a resumed run tries it again"
    )
    return [
        Row(columns, **base, method=m, status=Status.WORKER_DIED, error=message)
        for m in config.methods
    ]


def _finished_states(rows: list[dict], methods: tuple[str, ...]) -> set[int]:
    """States whose latest row of every method is final (not one a resumed run retries)."""
    latest: dict[tuple[int, str], str] = {}
    for row in rows:
        latest[int(row["trial_id"]), row["method"]] = row["status"]
    seen: dict[int, set[str]] = {}
    for (trial_id, method), status in latest.items():
        if not Status(status).retried:
            seen.setdefault(trial_id, set()).add(method)
    return {trial_id for trial_id, done in seen.items() if set(methods) <= done}


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
