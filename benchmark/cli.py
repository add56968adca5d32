"""`tsmrpm-bench`: the benchmark's command line."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from benchmark.grid import PAPER_GRID


def _registration_quality(args: argparse.Namespace) -> int:
    from benchmark.registration_quality import measure, summarize

    variants = args.variant or ["default", "root-anchored"]
    rows = measure(PAPER_GRID, variants, every=args.every, workers=args.workers)
    summary = summarize(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    rows.to_csv(args.out / "registrations.csv", index=False)
    summary.to_csv(args.out / "summary.csv")
    print(summary.T.to_string(float_format=lambda value: f"{value:.4f}"))
    print(f"wrote {args.out / 'registrations.csv'} and {args.out / 'summary.csv'}")
    return 0


def _reachability(args: argparse.Namespace) -> int:
    from benchmark.grid import StateGrid
    from benchmark.reachability import measure, workspace_coverage

    # TSM-RPM plans relative to the root depend on the rope's shape only (L0, theta_c).
    grid = PAPER_GRID if args.method == "tps-rpm" else StateGrid((0.0,), (0.0,), (0.0,))
    rows = measure(grid, args.method, every=args.every)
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


def _perf(args: argparse.Namespace) -> int:
    from benchmark.perf import registration_times, simulation_step_cost

    figures = {**registration_times(args.states), **simulation_step_cost(args.trials)}
    for name, value in figures.items():
        print(f"{name:28s} {value:.4g}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tsmrpm-bench",
        description="Benchmark of TPS-RPM and TSM-RPM trajectory transfer on a rope.",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    quality = commands.add_parser(
        "registration-quality",
        help="rate of good registrations of the training rope over the paper's 7350 states",
        description=(
            "Register the training rope (the equal-sided L) onto every test state of the "
            "paper's grid and count the registrations that keep the rope's ends and order."
        ),
    )
    quality.add_argument("--out", type=Path, default=Path("results/registration-quality"))
    quality.add_argument("--every", type=int, default=1, help="use every N-th state (1: all 7350)")
    quality.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="worker processes"
    )
    quality.add_argument(
        "--variant",
        action="append",
        choices=["default", "root-anchored", "plain"],
        help="registration variant (repeatable; default: default and root-anchored)",
    )
    quality.set_defaults(handler=_registration_quality)

    reach = commands.add_parser(
        "reachability",
        help="fraction of the plans' waypoints the free arm reaches with the gripper down",
        description=(
            "Plan the straightening demonstration onto the grid's states and check every "
            "waypoint by IK (TPS-RPM plans are cut where they overstretch the rope; TSM-RPM "
            "plans are checked on the 42 rope shapes, which fix them relative to the root)."
        ),
    )
    reach.add_argument("--method", choices=["tps-rpm", "tsm-rpm"], default="tsm-rpm")
    reach.add_argument("--every", type=int, default=1, help="use every N-th state")
    reach.add_argument("--out", type=Path, default=Path("results/reachability"))
    reach.set_defaults(handler=_reachability)

    perf = commands.add_parser(
        "perf",
        help="registration time and simulation step cost (medians, with same-process baselines)",
        description=(
            "Time tps_rpm with the default and the plain configuration, and the cost of a "
            "simulation step while both arms track a TSM-RPM plan against the idle scene."
        ),
    )
    perf.add_argument("--states", type=int, default=20, help="grid states to register")
    perf.add_argument("--trials", type=int, default=3, help="simulated trials")
    perf.set_defaults(handler=_perf)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for option in ("every", "states", "trials"):
        if getattr(args, option, 1) < 1:
            print(f"tsmrpm-bench: error: --{option} must be >= 1", file=sys.stderr)
            return 2
    return args.handler(args)


if __name__ == "__main__":
    raise SystemExit(main())
