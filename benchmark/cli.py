"""`tsmrpm-bench`: the benchmark's command line."""

from __future__ import annotations

import argparse
import collections
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tsmrpm_bench.diagnostics import QUALITY_VARIANTS, REACHABILITY_METHODS
from tsmrpm_bench.errors import UserError

import tsmrpm

DEFAULT_CONFIG = "paper"
# Bounds of the options that start processes or wait.
MAX_WORKERS = 256
MAX_TIMEOUT_S = 3600


class _Progress:
    """A bar with rate and ETA on a terminal; a plain line every 30 s otherwise. The rate is
    of the trials finished since the first one, over the last `window_s` at most: the
    start-up (the demonstration, the workers, a first compile) is not in it, and a machine
    that slows down or speeds up shows in the ETA within minutes. No ETA until two trials
    are in."""

    def __init__(self, stream=sys.stderr, clock=time.monotonic, window_s: float = 300.0):
        self.stream, self.tty, self.clock, self.window_s = stream, stream.isatty(), clock, window_s
        self.started = clock()
        self.last_line = self.started
        self.finished: collections.deque[tuple[float, int]] = collections.deque()

    def __call__(self, done: int, total: int) -> None:
        now = self.clock()
        self.finished.append((now, done))
        while len(self.finished) > 2 and now - self.finished[1][0] > self.window_s:
            self.finished.popleft()
        first_s, first_done = self.finished[0]
        rate = (done - first_done) / (now - first_s) if now > first_s else 0.0
        eta = (total - done) / rate if rate > 0 else float("inf")
        text = f"{done}/{total} trials  {rate:.2f}/s  ETA {_clock(eta)}"
        if self.tty:
            filled = int(30 * done / max(total, 1))
            end = "\n" if done == total else ""
            print(f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}", end=end, file=self.stream)
            self.stream.flush()
        elif now - self.last_line >= 30 or done == total:
            self.last_line = now
            print(text, file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    if not seconds < 1e7:
        return "--:--"
    minutes, secs = divmod(int(seconds), 60)
    return f"{minutes // 60}:{minutes % 60:02d}:{secs:02d}"


def _trial_ids(args: argparse.Namespace, config) -> list[int]:
    ids = config.trial_ids()
    if args.trials is not None:
        try:
            chosen = sorted({int(part) for part in args.trials.split(",") if part.strip()})
        except ValueError:
            raise UsageError(
                f"--trials must be comma-separated trial ids, got {args.trials!r}"
            ) from None
        bad = [t for t in chosen if not 0 <= t < config.trial_count()]
        if not chosen or bad:
            raise UsageError(
                f"--trials must name ids in 0..{config.trial_count() - 1}, got {args.trials!r}"
            )
        ids = chosen
    if args.limit is not None:
        ids = ids[: args.limit]
    return ids


def default_out(name_or_path: str) -> Path:
    """A run's folder when --out is not given: results/NAME, NAME the config's file name
    without .toml ("paper" for the shipped paper config, "mine" for mine.toml)."""
    from tsmrpm_bench import configs

    return Path("results") / configs.resolve(name_or_path).stem


def _load_config(name_or_path: str):
    """The config a --config names: a file, or a shipped config's name ("paper", "smoke")."""
    from tsmrpm_bench import configs
    from tsmrpm_bench.config import ConfigError, load_config

    try:
        return load_config(configs.resolve(name_or_path))
    except FileNotFoundError as error:
        raise ConfigError(str(error)) from None


def _run_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`run`'s options."""
    run = add_command(
        "run",
        help="the benchmark sweep: every state of a config, each method, simulated",
        description=(
            "Record the demonstration, then plan, execute and measure every trial of the "
            "config; rows go to OUT/trials.csv, the run's provenance to OUT/run.json."
        ),
    )
    run.add_argument(
        "--config", default=DEFAULT_CONFIG, help="a TOML file, or a shipped config's name"
    )
    run.add_argument(
        "--out", type=Path, help="output folder (default: results/NAME, NAME the config's name)"
    )
    run.add_argument(
        "--workers",
        type=_at_most(MAX_WORKERS),
        help=(
            "worker processes of the local pool or the local Dask cluster (default: the CPU "
            "count); with --scheduler, states kept in flight are twice this (default: the "
            "cluster's worker threads)"
        ),
    )
    run.add_argument(
        "--executor",
        choices=["process", "dask"],
        default="process",
        help="a local pool of processes (default), or a Dask cluster (needs the dask extra)",
    )
    run.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help=(
            "with --executor dask: a running Dask scheduler to connect to, e.g. "
            "tcp://10.0.0.5:8786 (default: start a local cluster of --workers processes)"
        ),
    )
    run.add_argument(
        "--scheduler-timeout",
        type=_at_most(MAX_TIMEOUT_S),
        default=30,
        metavar="SECONDS",
        help="how long to wait for the scheduler to answer and for its first worker",
    )
    subset = run.add_mutually_exclusive_group()
    subset.add_argument("--trials", help="only these trial ids, e.g. 3,17,250")
    subset.add_argument("--limit", type=_positive, help="only the first K trials")
    run.add_argument("--resume", action="store_true", help="run only the trials OUT lacks")
    run.add_argument(
        "--dry-run", action="store_true", help="write OUT/states.csv and count the trials"
    )
    run.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from tsmrpm_bench.engines import import_engine
    from tsmrpm_bench.run_folder import RunFolder
    from tsmrpm_bench.sweep import write_states

    config = _load_config(args.config)
    if args.out is None:
        args.out = default_out(args.config)
    ids = _trial_ids(args, config)
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    methods = len(config.methods)
    if args.dry_run:
        with RunFolder(args.out).hold():  # not while a run writes the folder
            path = write_states(config, ids, args.out)
        print(f"{_counts(config, ids)} = {len(ids) * methods} rows; wrote {path}")
        return 0
    import_engine(config.simulation)  # a missing simulator is said before any work
    _compile_registration()
    info = _sweep(args, config, ids)
    statuses = ", ".join(f"{k} {v}" for k, v in sorted(info["statuses"].items()))
    rate = info["trials_run"] / info["wall_s"] if info["wall_s"] > 0 else 0.0
    print(
        f"{info['rows']} rows ({statuses}); ran {info['trials_run']} trials in "
        f"{info['wall_s']:.1f} s ({rate:.2f} trials/s); wrote {args.out / 'trials.csv'}"
    )
    return 0


def _compile_registration(stream=sys.stderr, notice_after_s: float = 2.0) -> None:
    """Compile the registration's kernels here, once, before the workers start (they then load
    them from numba's cache), and say so when that takes long: on a machine's first run it
    is about 16 s of CPU, and no trial finishes meanwhile."""
    from tsmrpm.rpm import compiled_kernels

    if compiled_kernels(required=False) is None:  # no numba: the NumPy backend compiles nothing
        return
    notice = threading.Timer(
        notice_after_s,
        lambda: print(
            "compiling the registration (once on this machine, about 16 s of CPU; later runs "
            "load it from numba's cache) ...",
            file=stream,
            flush=True,
        ),
    )
    notice.daemon = True
    notice.start()
    try:
        angles = np.linspace(0.0, np.pi / 2, 11)
        rope = np.column_stack([np.cos(angles), np.sin(angles)]) * 0.2
        tsmrpm.tps_rpm(rope, rope[::-1] + 0.01)
    finally:
        notice.cancel()


def _counts(config, ids: list[int]) -> str:
    """What `ids` are: "N trials x M methods", with their states and settings where swept."""
    trials = f"{len(ids)} trials"
    if len(config.settings) > 1:
        states = len({trial_id % len(config.states) for trial_id in ids})
        settings = len({trial_id // len(config.states) for trial_id in ids})
        trials += f" ({states} states x {settings} settings)"
    return f"{trials} x {len(config.methods)} methods"


def _sweep(args: argparse.Namespace, config, ids: list[int]) -> dict:
    """The sweep of `_run` on the executor the options name; run.json's data."""
    from tsmrpm_bench.sweep import run_sweep

    def started(info: dict) -> None:
        done, kept = info["trials_already_done"], info["trials_kept_beyond_requested"]
        if done or kept:
            beyond = f"; {kept} more trials of this config in the folder are kept" if kept else ""
            print(
                f"resuming {args.out}: {done} of {len(ids)} trials already done, running the "
                f"other {len(ids) - done}{beyond}",
                flush=True,
            )

    from tsmrpm_bench import configs

    source = str(configs.resolve(args.config).resolve())
    workers = min(args.workers or os.cpu_count() or 1, len(ids))  # no more than trials
    head = f"{args.config}: {_counts(config, ids)}, task {config.task}"
    if args.executor == "process":
        print(f"{head}, {workers} workers -> {args.out}", flush=True)
        return run_sweep(
            config, args.out, ids, workers, resume=args.resume, progress=_Progress(),
            executor_info={"kind": "process", "workers": workers}, command=_command(),
            started=started, config_file=source,
        )  # fmt: skip
    from tsmrpm_bench.cluster import dask_executor

    with dask_executor(workers, args.scheduler, args.scheduler_timeout) as cluster:
        where = f"at {args.scheduler}" if args.scheduler else "local"
        # On another's cluster --workers only sets how many states are kept in flight.
        workers = args.workers if args.scheduler and args.workers else cluster.workers
        print(
            f"{head}, Dask cluster {where} ({cluster.workers} worker threads) -> {args.out}",
            flush=True,
        )
        return run_sweep(
            config, args.out, ids, workers, resume=args.resume, progress=_Progress(),
            executor_factory=cluster.make, worker_lost=cluster.worker_lost,
            executor_info=cluster.info, command=_command(), started=started, config_file=source,
        )  # fmt: skip


def _command() -> list[str]:
    """The command line that started the run (for run.json: `report` quotes it to resume)."""
    return ["tsmrpm-bench", *sys.argv[1:]]


def _report_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`report`'s options."""
    report = add_command(
        "report",
        help="Table I, figures and report.md of a finished run",
        description=(
            "Read OUT/trials.csv (and OUT/run.json, OUT/demos/) and write table1.md, "
            "table1.csv, figures/*.png and report.md into OUT."
        ),
    )
    report.add_argument("out", type=Path, help="the run's output folder")
    report.add_argument(
        "--partial",
        action="store_true",
        help="report an unfinished run's rows so far (rows.csv), marked partial",
    )
    report.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    from tsmrpm_bench.report import write_report

    written = write_report(args.out, partial=args.partial)
    print((args.out / "report.md").read_text().split("## Table I")[0].strip())
    print(f"wrote {len(written)} files into {args.out}")
    return 0


def _show_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`show`'s options."""
    show = add_command(
        "show",
        help="replay one trial in the GUI, or headless into a GIF or a PNG strip",
        description=(
            "Run one trial again and print its row: a trial of a run folder (with that run's "
            "config and demonstration), or of a config."
        ),
    )
    show.add_argument(
        "run", nargs="?", type=Path, help="a run's output folder (default: --config's trials)"
    )
    show.add_argument(
        "--config", help=f"a TOML file, or a shipped config's name (default: {DEFAULT_CONFIG})"
    )
    show.add_argument("--trial", type=int, required=True, help="trial id")
    show.add_argument(
        "--method",
        help="a method's name, or several separated by commas, shown side by side (default: "
        "the config's methods)",
    )
    show.add_argument(
        "--view", choices=["top", "perspective"], default="perspective", help="viewpoint"
    )
    show.add_argument("--gui", action="store_true", help="in the PyBullet GUI (needs a display)")
    show.add_argument("--gif", type=Path, help="write an animated GIF (TinyRenderer)")
    show.add_argument("--png", type=Path, help="write a strip of frames as PNG")
    show.add_argument(
        "--demos", type=Path, help="folder of saved demonstrations (default: record one)"
    )
    show.set_defaults(handler=_show)


def _show(args: argparse.Namespace) -> int:
    import tempfile

    from tsmrpm_bench.engines import ENGINES
    from tsmrpm_bench.methods import METHODS
    from tsmrpm_bench.show import gui_unavailable, run_of, show

    if args.run is not None and args.config is not None:
        raise UsageError("give a run folder or --config, not both")
    if args.run is not None:
        config, run_demos = run_of(args.run)
    else:
        config, run_demos = _load_config(args.config or DEFAULT_CONFIG), None
    if not 0 <= args.trial < config.trial_count():
        raise UsageError(
            f"--trial must name a trial_id in 0..{config.trial_count() - 1}, got {args.trial}"
        )
    named = (args.method or "").split(",")
    methods = tuple(m.strip() for m in named if m.strip()) or config.methods
    for method in methods:
        METHODS.get(method)
    if args.gui and (reason := gui_unavailable()):
        raise UsageError(reason)
    engine = ENGINES.get(config.simulation.engine)
    if args.gui and not engine.shows_window:
        raise UsageError(
            f"the {engine.name} engine opens no window: run show with --gif or --png instead"
        )
    if (args.gui or args.gif or args.png) and not engine.renders:
        raise UsageError(
            f"the {engine.name} engine's scene renders no images here: run show without "
            "--gui, --gif and --png to print the trial's row"
        )
    with tempfile.TemporaryDirectory() as scratch:
        demos = args.demos or run_demos or Path(scratch)
        results = show(config, demos, args.trial, methods, args.gui, args.gif, args.png, args.view)
    for result in results:
        for key, value in result.row.as_dict().items():
            print(f"{key:24s} {value}")
    for path in (args.gif, args.png):
        if path:
            print(f"wrote {path}")
    return 0


def _compare_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`compare`'s options."""
    compare = add_command(
        "compare",
        help="are two runs' rows identical apart from timing; Table I's differences",
        description=(
            "Match the rows of two runs on (trial_id, method): list the rows one lacks and the "
            "cells that differ (timing columns aside), and per method the paired difference "
            "B - A of Table I's figures with 95% intervals. Exit status 0 when identical, 1 "
            "when not."
        ),
    )
    compare.add_argument("run_a", type=Path, help="a run folder (or its trials.csv)")
    compare.add_argument("run_b", type=Path, help="another run folder")
    compare.add_argument(
        "--rtol",
        type=float,
        default=0.0,
        help="numeric cells within this relative difference count as equal (default: "
        "%(default)s, identical to the last digit)",
    )
    compare.set_defaults(handler=_compare)


def _compare(args: argparse.Namespace) -> int:
    from tsmrpm_bench.compare import compare_runs, summary

    comparison = compare_runs(args.run_a, args.run_b, args.rtol)
    print(summary(comparison, args.run_a, args.run_b))
    return 0 if comparison.identical else 1


def _registration_quality_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`registration-quality`'s options."""
    quality = add_command(
        "registration-quality",
        help="rate of good registrations of the training rope over the paper's 7350 states",
        description=(
            "Register the training rope (the equal-sided L) onto every test state of the "
            "paper's grid and count the registrations that keep the rope's ends and order."
        ),
    )
    quality.add_argument(
        "--config", default=DEFAULT_CONFIG, help="a TOML file or shipped config: its grid"
    )
    quality.add_argument(
        "--out", type=Path, default=Path("results/registration-quality"), help="output folder"
    )
    quality.add_argument(
        "--every",
        type=_positive,
        default=1,
        help="use the states whose trial id is a multiple of N (1: every state of the grid)",
    )
    quality.add_argument(
        "--workers",
        type=_at_most(MAX_WORKERS),
        default=os.cpu_count() or 1,
        help="worker processes",
    )
    quality.add_argument(
        "--variant",
        action="append",
        choices=QUALITY_VARIANTS,
        help="registration variant (repeatable; default: default and root-anchored)",
    )
    quality.add_argument(
        "--clouds",
        action="store_true",
        help="register onto point clouds of known ropes instead (even, uneven, occluded, 3D, "
        "helix; see diagnostics/cloud_quality.py), --cases of each",
    )
    quality.add_argument(
        "--cases", type=_positive, default=100, help="clouds per family with --clouds"
    )
    quality.add_argument(
        "--observed",
        action="store_true",
        help="register onto what the config's trials observe instead (a camera's cloud, and "
        "the rope traced in it): every --every-th trial of the config's list, per setting",
    )
    quality.set_defaults(handler=_registration_quality)


def _registration_quality(args: argparse.Namespace) -> int:
    if args.clouds:
        return _cloud_quality(args)
    if args.observed:
        return _observed_quality(args)
    from tsmrpm_bench.diagnostics.registration_quality import measure, summarize

    variants = args.variant or ["default", "root-anchored"]
    grid = _load_config(args.config).grid
    states = len(range(0, len(grid), args.every))
    print(
        f"registering {states} of {len(grid)} states (every {args.every}-th by trial id) x "
        f"{len(variants)} variants",
        file=sys.stderr,
        flush=True,
    )
    rows = measure(grid, variants, every=args.every, workers=args.workers, progress=_Progress())
    summary = summarize(rows)
    _save_quality(args.out, rows, summary, summary.T, "registrations.csv", "summary.csv")
    return 0


def _save_quality(out: Path, rows, summary, shown, rows_name: str, summary_name: str) -> None:
    """A quality check's rows and summary as CSV in `out`; `shown` (the summary, or its
    transpose) printed, then what was written."""
    out.mkdir(parents=True, exist_ok=True)
    rows.to_csv(out / rows_name, index=False)
    summary.to_csv(out / summary_name)
    print(shown.to_string(float_format=lambda value: f"{value:.4f}"))
    print(f"wrote {out / rows_name} and {out / summary_name}")


def _observed_quality(args: argparse.Namespace) -> int:
    from tsmrpm_bench.diagnostics.registration_quality import measure_observed

    config = _load_config(args.config)
    ids = config.trial_ids()[:: args.every]
    print(f"registering onto what {len(ids)} trials of {args.config} observe", file=sys.stderr)
    rows = measure_observed(config, ids)
    summary = rows.groupby(["setting", "target"], sort=False).agg(
        trials=("good", "size"), good=("good", "mean"), points=("points", "median")
    )
    _save_quality(args.out, rows, summary, summary, "registrations.csv", "summary.csv")
    return 0


def _cloud_quality(args: argparse.Namespace) -> int:
    from tsmrpm_bench.diagnostics.cloud_quality import FAMILIES, measure, summarize

    families = list(FAMILIES)
    print(
        f"registering {args.cases} seeded clouds of each of {len(families)} families",
        file=sys.stderr,
        flush=True,
    )
    rows = measure(families, cases=args.cases)
    summary = summarize(rows)
    _save_quality(args.out, rows, summary, summary, "clouds.csv", "clouds-summary.csv")
    return 0


def _reachability_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`reachability`'s options."""
    reach = add_command(
        "reachability",
        help="fraction of the plans' waypoints the free arm reaches with the gripper down",
        description=(
            "Plan the straightening demonstration onto the grid's states and check every "
            "waypoint by IK (TPS-RPM plans are cut where they overstretch the rope; TSM-RPM "
            "plans are checked on the 42 rope shapes, which fix them relative to the root)."
        ),
    )
    reach.add_argument(
        "--method",
        choices=REACHABILITY_METHODS,
        default=REACHABILITY_METHODS[-1],
        help="whose plans",
    )
    reach.add_argument(
        "--config", default=DEFAULT_CONFIG, help="a TOML file or shipped config: its grid"
    )
    reach.add_argument(
        "--every",
        type=_positive,
        default=1,
        help="use the states whose trial id is a multiple of N (TSM-RPM: of the rope shapes)",
    )
    reach.add_argument(
        "--out", type=Path, default=Path("results/reachability"), help="output folder"
    )
    reach.set_defaults(handler=_reachability)


def _reachability(args: argparse.Namespace) -> int:
    from tsmrpm_bench.diagnostics.reachability import measure, planned_grid, workspace_coverage

    grid = planned_grid(_load_config(args.config).grid, args.method)
    states = len(range(0, len(grid), args.every))
    print(
        f"planning {states} of {len(grid)} states (every {args.every}-th by trial id)",
        file=sys.stderr,
        flush=True,
    )
    rows = measure(grid, args.method, every=args.every, progress=_Progress())
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"reachability-{args.method}.csv"
    rows.to_csv(path, index=False)
    states = rows.groupby("trial_id")["reachable"].all()
    print(
        f"{args.method}: {rows['reachable'].mean():.4f} of {len(rows)} waypoints reachable; "
        f"every waypoint reachable in {states.mean():.4f} of {len(states)} states; "
        f"median IK error {rows['ik_error_m'].median():.2e} m; wrote {path}"
    )
    disc = workspace_coverage()
    band = disc[disc["y_root_m"] >= -0.1 - 1e-9]
    print(
        f"workspace: {disc['reachable'].mean():.4f} of {len(disc)} points of a 5 cm grid within "
        f"40.5 cm of the root reachable; {band['reachable'].mean():.4f} of the {len(band)} "
        "with y >= -10 cm (root frame)"
    )
    return 0


def _perf_parser(add_command: Callable[..., argparse.ArgumentParser]) -> None:
    """`perf`'s options."""
    perf = add_command(
        "perf",
        help="the benchmark of record: registration and simulation costs (medians, ratios "
        "against baselines run in the same process)",
        description=(
            "Time tps_rpm (default and plain configurations) on ropes of 21 to 200 points "
            "beside a straightforward NumPy TPS-RPM and the NumPy reference, the throughput of "
            "tps_rpm_many, the first call in a fresh process, and the cost of a simulation "
            "step while the arms track a plan against the idle scene; writes OUT/perf.json."
        ),
    )
    perf.add_argument(
        "--out",
        type=Path,
        default=Path("results/perf"),
        help="output folder (default: %(default)s)",
    )
    perf.add_argument(
        "--trials",
        type=_at_most(100),
        default=3,
        help="simulated trials (default: %(default)s)",
    )
    perf.set_defaults(handler=_perf)


def _perf(args: argparse.Namespace) -> int:
    from tsmrpm_bench.diagnostics.perf import format_perf, run_perf

    figures = run_perf(args.out, trials=args.trials)
    print(format_perf(figures))
    print(f"wrote {args.out / 'perf.json'}")
    return 0


# Every command's options, each defined beside its handler, in the order --help lists them.
COMMANDS = (
    _run_parser,
    _report_parser,
    _show_parser,
    _compare_parser,
    _registration_quality_parser,
    _reachability_parser,
    _perf_parser,
)


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's default after its help, unless the help states it in words or there is
    none to state (None, or off for a flag)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, False) or "(default" in text:
            return text
        return super()._get_help_string(action) or text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tsmrpm-bench",
        formatter_class=_DefaultsHelp,
        description="Benchmark of TPS-RPM and TSM-RPM trajectory transfer on a rope.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {tsmrpm.__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    def add_command(name: str, **kwargs: Any) -> argparse.ArgumentParser:
        """A subcommand whose --help shows its defaults."""
        return commands.add_parser(name, formatter_class=_DefaultsHelp, **kwargs)

    for add in COMMANDS:
        add(add_command)
    return parser


def _positive(text: str, maximum: int | None = None) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    if maximum is not None and value > maximum:
        raise argparse.ArgumentTypeError(f"expected at most {maximum}, got {value}")
    return value


def _at_most(maximum: int):
    """An argparse type: a positive integer up to `maximum`."""

    def parse(text: str) -> int:
        return _positive(text, maximum)

    return parse


def main(argv: list[str] | None = None) -> int:
    """Run a command; every expected failure (a `UserError`) is one line on stderr and exit
    status 2, an interruption exit status 130 (SIGINT) or 143 (SIGTERM), and anything else
    its traceback, as a bug, with exit status 1."""
    args = build_parser().parse_args(argv)
    from tsmrpm_bench.engines import import_quietly

    import_quietly()
    on_term = _raise_on_sigterm()
    try:
        return args.handler(args)
    except KeyboardInterrupt as stop:
        from tsmrpm_bench.sweep import SweepInterrupted

        cause = stop.cause if isinstance(stop, SweepInterrupted) else stop
        what = "terminated" if isinstance(cause, Terminated) else "interrupted"
        if isinstance(stop, SweepInterrupted):
            message = (
                f"{what} after {stop.done} of {stop.total} trials; rerun with --resume to go on"
            )
        else:
            message = what
        print(f"\ntsmrpm-bench: {message}", file=sys.stderr)
        return 143 if isinstance(cause, Terminated) else 130
    except ModuleNotFoundError as error:
        extra = EXTRA_OF_MODULE.get((error.name or "").split(".")[0])
        if extra is None:
            raise
        print(
            f"tsmrpm-bench: error: {args.command} needs the {extra} extra ({error.name} is "
            f"not installed): pip install 'tsmrpm[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except UserError as error:
        print(f"tsmrpm-bench: error: {error or type(error).__name__}", file=sys.stderr)
        return 2
    except Exception:  # noqa: BLE001 - not swallowed: its traceback, as a bug
        import traceback

        traceback.print_exc()
        print(
            "tsmrpm-bench: this is a bug in tsmrpm-bench, not a mistake of yours: please report "
            f"it with the command and the traceback above (version {tsmrpm.__version__})",
            file=sys.stderr,
        )
        return 1
    finally:
        if on_term is not None:
            signal.signal(signal.SIGTERM, on_term)


class UsageError(UserError, ValueError):
    """Options that cannot be used together, or a value an option cannot take."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that a run stops as on Ctrl-C: in order, with
    its run.json saying so."""


# The optional dependencies the commands import, by the extra that installs them.
EXTRA_OF_MODULE = {
    **dict.fromkeys(["pybullet", "pandas", "matplotlib", "PIL", "threadpoolctl"], "bench"),
    **dict.fromkeys(["dask", "distributed"], "dask"),
    "gymnasium": "gym",
    "mujoco": "mujoco",
}


def _raise_on_sigterm():
    """Turn SIGTERM into Terminated in the main thread; the previous handler, or None where
    handlers cannot be set (another thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def terminate(signum, frame):
        raise Terminated()

    return signal.signal(signal.SIGTERM, terminate)


if __name__ == "__main__":
    raise SystemExit(main())
