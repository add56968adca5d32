"""`tsmrpm-bench`: the benchmark's command line."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from benchmark.grid import PAPER_GRID


def _registration_quality(args: argparse.Namespace) -> int:
    from benchmark.registration_quality import VARIANTS, measure, summarize

    variants = args.variant or list(VARIANTS)
    rows = measure(PAPER_GRID, variants, every=args.every, workers=args.workers)
    summary = summarize(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    rows.to_csv(args.out / "registrations.csv", index=False)
    summary.to_csv(args.out / "summary.csv")
    print(summary.T.to_string(float_format=lambda value: f"{value:.4f}"))
    print(f"wrote {args.out / 'registrations.csv'} and {args.out / 'summary.csv'}")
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
        choices=["default", "root-anchored"],
        help="registration variant (repeatable; default: all)",
    )
    quality.set_defaults(handler=_registration_quality)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "every", 1) < 1:
        print("tsmrpm-bench: error: --every must be >= 1", file=sys.stderr)
        return 2
    return args.handler(args)


if __name__ == "__main__":
    raise SystemExit(main())
