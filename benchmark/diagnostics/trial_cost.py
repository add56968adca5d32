"""CPU cost of the benchmark's states, of this checkout against another commit's, side by side.

For each state, the CPU seconds (`time.process_time`) of its trials (observation, planning,
execution, metrics) in one process, after one state of warm-up; the demonstration is recorded
first and not counted. Only what every version of the harness has is used (`load_config`,
`load_or_record`, `Scene`, and `run_trial` or an older checkout's `run_state`), so an older
checkout's environment runs this file
too. One command measures both, on the same states::

    .venv/bin/python benchmark/diagnostics/trial_cost.py --against OLD [--stride 61]

runs OLD/.venv/bin/python on this file with OLD/configs/paper.toml beside this checkout's
measurement of configs/paper.toml. Started together, the two processes take a core each and
see the same load at the same time, which on a shared machine matters more than anything else
(the one done first runs states on, unmeasured, until the other is done too). The figure of
record is the median over states of the per-state ratio, next to the ratio of the totals.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _threads in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_threads] = "1"  # one BLAS thread, as the sweep's workers (set before numpy)

DEFAULT_STRIDE = 61  # 121 states spread over the paper's grid


def measure(
    config_path: Path,
    trials: list[int] | None,
    stride: int,
    done: Path | None = None,
    partner_done: Path | None = None,
) -> dict:
    """Per-state CPU seconds of `trials` (default: every `stride`-th state of the grid);
    `done` is created when they are measured, and states are run on, unmeasured, until
    `partner_done` exists."""
    load_config = _harness("config").load_config
    load_or_record = _harness("demonstration").load_or_record
    Scene = _harness("sim.scene").Scene
    trial_module = _harness("trial")
    config = load_config(config_path)

    def run_state(trial_id, config, demo, scene):
        if hasattr(trial_module, "run_trial"):  # since tasks own their trials
            return trial_module.run_trial(config.trial(trial_id), demo, scene)
        return trial_module.run_state(trial_id, config, demo, scene)

    states = trials if trials is not None else list(range(0, len(config.grid), stride))
    with tempfile.TemporaryDirectory() as demos, Scene(config.simulation) as scene:
        demo = load_or_record(Path(demos), config.task, config.demo_frames, config.simulation)
        run_state(states[0], config, demo, scene)  # warm-up: first loads, caches
        seconds = {}
        for trial_id in states:
            started = time.process_time()
            run_state(trial_id, config, demo, scene)
            seconds[str(trial_id)] = time.process_time() - started
        if done is not None:
            done.touch()
        # Keep the core as busy as the partner's until it is done too, so that every measured
        # state of both ran under the same load.
        extra = 0
        while partner_done is not None and not partner_done.exists():
            run_state(states[extra % len(states)], config, demo, scene)
            extra += 1
    return {"config": str(config_path), "cpu_s": seconds}


def _harness(module: str):
    """A module of the installed harness: `tsmrpm_bench.X`, or before the package had that
    name (commits up to 7bce5c4), the top-level `benchmark.X` and `sim.X`."""
    import importlib

    try:
        return importlib.import_module(f"tsmrpm_bench.{module}")
    except ModuleNotFoundError:
        return importlib.import_module(
            module if module.startswith("sim.") else f"benchmark.{module}"
        )


def against(old_checkout: Path, trials: str | None, stride: int) -> str:
    """Measure `old_checkout` (with its own .venv and configs/paper.toml) and this checkout
    side by side; the comparison."""
    here = Path(__file__).resolve().parents[2]
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        selection = ["--stride", str(stride)] + (["--trials", trials] if trials else [])
        old = subprocess.Popen(
            [
                str(old_checkout / ".venv" / "bin" / "python"), __file__,
                "--config", str(old_checkout / "configs" / "paper.toml"),
                "--out", str(folder / "old.json"), *selection,
                "--done", str(folder / "old.done"), "--partner-done", str(folder / "new.done"),
            ],
            stdout=subprocess.DEVNULL,
        )  # fmt: skip
        chosen = None if trials is None else [int(t) for t in trials.split(",")]
        new = measure(
            here / "configs" / "paper.toml",
            chosen,
            stride,
            folder / "new.done",
            folder / "old.done",
        )
        if old.wait() != 0:
            raise RuntimeError(f"the measurement of {old_checkout} failed")
        return compare(json.loads((folder / "old.json").read_text()), new)


def compare(old: dict, new: dict) -> str:
    """The per-state ratio new / old (median and quartiles) and the ratio of the totals."""
    shared = sorted(set(old["cpu_s"]) & set(new["cpu_s"]), key=int)
    if not shared:
        raise ValueError("Expected the two measurements to share states, they share none.")
    ratios = [new["cpu_s"][k] / old["cpu_s"][k] for k in shared]
    quartiles = statistics.quantiles(ratios, n=4)
    old_total = sum(old["cpu_s"][k] for k in shared)
    new_total = sum(new["cpu_s"][k] for k in shared)
    return (
        f"{len(shared)} states: old {old_total / len(shared):.3f} s, new "
        f"{new_total / len(shared):.3f} s of CPU per state; new / old per state: median "
        f"{statistics.median(ratios):.3f} [IQR {quartiles[0]:.3f}, {quartiles[2]:.3f}], "
        f"of the totals {new_total / old_total:.3f}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, help="a benchmark config (TOML)")
    parser.add_argument("--trials", help="comma-separated state ids (default: every --stride)")
    parser.add_argument("--stride", type=int, default=DEFAULT_STRIDE)
    parser.add_argument("--out", type=Path, help="write the per-state seconds here (JSON)")
    parser.add_argument("--done", type=Path, help="create this file when measured")
    parser.add_argument(
        "--partner-done", type=Path, help="then keep running states until this file exists"
    )
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("OLD", "NEW"))
    parser.add_argument(
        "--against", type=Path, help="a checkout with its .venv: measure it and this side by side"
    )
    args = parser.parse_args(argv)
    if args.compare:
        old, new = (json.loads(path.read_text()) for path in args.compare)
        print(compare(old, new))
        return 0
    if args.against:
        print(against(args.against, args.trials, args.stride))
        return 0
    if args.config is None or args.out is None:
        parser.error("--config and --out are required unless --compare is given")
    trials = None if args.trials is None else [int(t) for t in args.trials.split(",")]
    figures = measure(args.config, trials, args.stride, args.done, args.partner_done)
    args.out.write_text(json.dumps(figures))
    seconds = figures["cpu_s"].values()
    print(f"{len(seconds)} states, {sum(seconds) / len(seconds):.3f} s of CPU per state")
    return 0


if __name__ == "__main__":
    sys.exit(main())
