"""Speed figures: registration time, and the cost of a simulation step with both arms tracking.

Each figure is the median of repeats, next to a baseline measured in the same process: a page
of NumPy TPS-RPM (`baseline_rpm`) for registration, the rope and table alone for the
simulation. `run_perf` is the benchmark of record (`tsmrpm-bench perf`): the
registration table (N = 21, 50, 100, 200 in 2D, 21 onto a 500-point cloud, 21 and 41 in 3D),
the many-registration throughput, the first call in a fresh process, the simulation step
costs and the Gymnasium environment's steps per second under a random policy, in perf.json.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tsmrpm_bench.diagnostics.baseline_rpm import baseline_tps_rpm
from tsmrpm_bench.diagnostics.cloud_quality import NOISE_M, along, rope_length
from tsmrpm_bench.engines import open_scene
from tsmrpm_bench.grid import PAPER_GRID, TRAINING_STATE, straightening_demo
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import execute

from tsmrpm import RPMConfig, tps_rpm, tps_rpm_many, tsm_transfer

PLAIN = RPMConfig(affine_regularization=0.0, rotation_starts=1)
DEFAULT = RPMConfig()
# The default before start pruning and cloud balancing (version 0.2): every start runs the
# whole schedule, every column sums to 1; it gives the 0.2 numbers bit for bit.
EXHAUSTIVE = RPMConfig(start_pruning=(), balance_cloud=False, thin_cloud=0.0)
# shape_distortion as the benchmark calls it: the run's settings with one rotation start.
DISTORTION = RPMConfig(rotation_starts=1)


@dataclass(frozen=True)
class Case:
    """A row of the registration table: `points` training nodes in `dim` dimensions onto
    `states` grid ropes of as many nodes, or (`cloud` > 0) onto clouds of `cloud` points evenly
    along them with 1.5 mm of noise; the NumPy reference is timed on `reference_states`."""

    dim: int
    points: int
    states: int
    reference_states: int
    cloud: int = 0

    @property
    def label(self) -> str:
        onto = f"{self.cloud}-point cloud" if self.cloud else f"{self.points}"
        return f"{self.dim}D {self.points} onto {onto}"


CASES = (
    Case(2, 21, 12, 4),
    Case(2, 21, 6, 1, cloud=500),
    Case(2, 50, 5, 2),
    Case(2, 100, 3, 1),
    Case(2, 200, 2, 1),
    Case(3, 21, 8, 3),
    Case(3, 41, 4, 1),
)
SWEEP_PLANS, SWEEP_DISTORTIONS = 7350, 14700


def _median_seconds(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def simulation_step_cost(trials: int = 3, config: SimConfig = SimConfig()) -> dict:
    """Milliseconds per step executing TSM-RPM plans (both arms tracking by IK every tick),
    against stepping the same scene with the arms idle; and the cost of setting a trial up
    (`Scene.build` in a scene that has run trials)."""
    demo = straightening_demo()
    per_step, idle_per_step, build = [], [], []
    with open_scene(config) as scene:
        for trial in range(trials):
            state = PAPER_GRID.state(1000 * trial + 123)
            nodes = state.nodes()
            plan = tsm_transfer(demo, nodes, 20).positions
            started = time.perf_counter()
            result = execute(scene, nodes, state.root_pose, 20, plan)
            per_step.append((time.perf_counter() - started) / max(result.steps, 1))
            started = time.perf_counter()
            scene.build(nodes, state.root_pose)
            build.append(time.perf_counter() - started)
            steps = result.steps
            started = time.perf_counter()
            for _ in range(steps):
                scene.step()
            idle_per_step.append((time.perf_counter() - started) / steps)
    step_ms = 1e3 * float(np.median(per_step))
    idle_ms = 1e3 * float(np.median(idle_per_step))
    return {
        "step_ms_tracking": step_ms,
        "step_ms_idle": idle_ms,
        "tracking_over_idle": step_ms / idle_ms,
        "wall_s_per_simulated_s": step_ms / 1e3 * (1.0 / config.time_step_s),
        "build_ms": 1e3 * float(np.median(build)),
    }


def camera_cost(states: int = 5, placement: str = "overhead") -> dict:
    """CPU milliseconds of the camera observation of a paper state (render and cloud, then
    tracing), against the CPU of that state's whole paper trial (both methods observed,
    planned, executed and scored from the nodes); medians over `states` grid states."""
    from tsmrpm_bench import configs
    from tsmrpm_bench.camera import CameraObservation, with_root
    from tsmrpm_bench.config import load_config
    from tsmrpm_bench.demonstration import load_or_record
    from tsmrpm_bench.trial import run_trial

    config = load_config(configs.resolve("paper"))
    model = CameraObservation(camera=placement, depth_noise=True)
    rope = config.simulation.rope
    render, trace, paper = [], [], []
    with tempfile.TemporaryDirectory() as demos, open_scene(config.simulation) as scene:
        demo = load_or_record(Path(demos), config.task, config.demo_frames, config.simulation)
        ids = np.linspace(0, len(config.states) - 1, states + 1).astype(int)
        for trial_id in ids:  # the first warms the scene and the registration up
            trial = config.trial(int(trial_id))
            nodes = trial.state.nodes(rope.length_m, rope.segments)
            started = time.process_time()
            run_trial(trial, demo, scene)
            paper.append(time.process_time() - started)
            scene.build(nodes, trial.state.root_pose)
            started = time.process_time()
            rng = np.random.default_rng(0)
            cloud, _ = model.cloud(scene, rng, trial.state.root_pose)
            rendered = time.process_time()
            model.trace(with_root(nodes, cloud), nodes, rope.length_m)
            render.append(rendered - started)
            trace.append(time.process_time() - rendered)
    render_ms, trace_ms = 1e3 * np.median(render[1:]), 1e3 * np.median(trace[1:])
    paper_ms = 1e3 * np.median(paper[1:])
    return {
        "placement": placement,
        "render_and_cloud_ms": float(render_ms),
        "trace_ms": float(trace_ms),
        "paper_state_ms": float(paper_ms),
        "share_of_a_paper_state": float((render_ms + trace_ms) / paper_ms),
    }


def env_steps_per_second(steps: int = 200, env_id: str = "tsmrpm/Straighten-v1") -> dict:
    """Steps per second of a Gymnasium environment under a random policy (actions drawn from
    its action space, seeded), resets and the end-of-episode scores included; the
    demonstration is recorded before the clock starts."""
    import gymnasium
    import tsmrpm_bench.envs  # noqa: F401 - registers the environments

    env = gymnasium.make(env_id)
    env.action_space.seed(0)
    env.reset(seed=0)
    episodes, ticks = 0, 0
    statuses: dict[str, int] = {}
    started = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            episodes += 1
            ticks += info["sim_steps"]
            status = str(info["row"]["status"])
            statuses[status] = statuses.get(status, 0) + 1
            env.reset()
    seconds = time.perf_counter() - started
    env.close()
    return {
        "env": env_id,
        "steps": steps,
        "steps_per_s": steps / seconds,
        "episodes": episodes,
        "sim_steps_per_episode": ticks / max(episodes, 1),
        **{f"episodes_{status}": count for status, count in sorted(statuses.items())},
    }


def _ropes(dim: int, points: int, states: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """The training rope and `states` grid ropes with `points` nodes; in 3D lifted off the
    table by a gentle arch (a different one for each state)."""
    ids = np.linspace(0, len(PAPER_GRID) - 1, states).astype(int)
    train = TRAINING_STATE.nodes(segments=points - 1)
    tests = [PAPER_GRID.state(int(i)).nodes(segments=points - 1) for i in ids]
    if dim == 3:
        arc = np.linspace(0.0, np.pi, points)
        train = np.column_stack([train, 0.02 * np.sin(arc)])
        tests = [
            np.column_stack([t, 0.01 * (1 + k % 3) * np.sin(arc + 0.3 * k)])
            for k, t in enumerate(tests)
        ]
    return train, tests


def _interleaved_ms(calls: dict, targets: list[np.ndarray], repeats: int) -> dict:
    """Median milliseconds of each call(target) over the targets and `repeats` rounds, the
    calls taking turns on each target so that a slow spell of the machine hits all alike."""
    samples: dict[str, list[float]] = {name: [] for name in calls}
    for target in targets:
        for _ in range(repeats):
            for name, call in calls.items():
                samples[name].append(_median_seconds(lambda c=call, t=target: c(t), 1))
    return {name: 1e3 * float(np.median(times)) for name, times in samples.items()}


def registration_table(cases=CASES, repeats: int = 3) -> list[dict]:
    """One row per case: medians in milliseconds of the NumPy baseline, `tps_rpm` with the
    default, exhaustive (0.2's default), plain and one-start (shape distortion) settings, the
    default on the NumPy reference backend, and the ratios."""
    rows = []
    for case in cases:
        train, tests = _ropes(case.dim, case.points, case.states)
        if case.cloud:
            rng = np.random.default_rng(0)
            tests = [
                along(test, np.linspace(0.0, rope_length(test), case.cloud))
                + rng.normal(0.0, NOISE_M, (case.cloud, case.dim))
                for test in tests
            ]
        tps_rpm(train, tests[0])  # compiled kernels loaded before the clock starts
        times = _interleaved_ms(
            {
                "baseline": lambda t, s=train: baseline_tps_rpm(s, t),
                "default": lambda t, s=train: tps_rpm(s, t, DEFAULT),
                "exhaustive": lambda t, s=train: tps_rpm(s, t, EXHAUSTIVE),
                "plain": lambda t, s=train: tps_rpm(s, t, PLAIN),
                "distortion": lambda t, s=train: tps_rpm(s, t, DISTORTION),
            },
            tests,
            repeats,
        )
        step = max(1, case.states // case.reference_states)
        reference = _interleaved_ms(
            {"reference": lambda t, s=train: tps_rpm(s, t, replace(DEFAULT, backend="numpy"))},
            tests[::step][: case.reference_states],
            1,
        )["reference"]
        rows.append(
            {
                "case": case.label,
                "dim": case.dim,
                "points": case.points,
                "cloud": case.cloud,
                **{f"{name}_ms": value for name, value in times.items()},
                "reference_default_ms": reference,
                "baseline_over_default": times["baseline"] / times["default"],
                "exhaustive_over_default": times["exhaustive"] / times["default"],
                "baseline_over_plain": times["baseline"] / times["plain"],
                "baseline_over_distortion": times["baseline"] / times["distortion"],
                "reference_over_default": reference / times["default"],
            }
        )
    return rows


def cloud_cost(rows: list[dict]) -> dict:
    """The default's time onto each cloud against its time onto as many nodes as it has."""
    nodes = {(r["dim"], r["points"]): r["default_ms"] for r in rows if not r["cloud"]}
    return {
        f"{r['case']} over {r['points']} onto {r['points']}": r["default_ms"]
        / nodes[(r["dim"], r["points"])]
        for r in rows
        if r["cloud"] and (r["dim"], r["points"]) in nodes
    }


def many_throughput(plans: int = 60, workers: int | None = None) -> dict:
    """Registrations per second of `tps_rpm_many` on grid ropes, `plans` default
    registrations and twice as many one-start ones (the benchmark's mix), serial and on
    `workers` threads, and the time the paper sweep's registrations would take."""
    workers = workers or os.cpu_count() or 1
    train, tests = _ropes(2, 21, plans)
    distortion_tests = tests + tests[::-1]
    tps_rpm_many(train, tests[:2], DEFAULT, workers=workers)
    figures: dict[str, float] = {"workers": workers}
    for label, count in (("serial", 1), ("parallel", workers)):
        started = time.perf_counter()
        tps_rpm_many(train, tests, DEFAULT, workers=count)
        plan_s = (time.perf_counter() - started) / len(tests)
        started = time.perf_counter()
        tps_rpm_many(train, distortion_tests, DISTORTION, workers=count)
        distortion_s = (time.perf_counter() - started) / len(distortion_tests)
        figures[f"{label}_plans_per_s"] = 1.0 / plan_s
        figures[f"{label}_distortions_per_s"] = 1.0 / distortion_s
        figures[f"{label}_paper_sweep_s"] = SWEEP_PLANS * plan_s + SWEEP_DISTORTIONS * distortion_s
    return figures


_FIRST_CALL = """
import time
started = time.perf_counter()
import numpy as np
import tsmrpm
imported = time.perf_counter()
arc = np.linspace(0.0, 0.4, 21)
source = np.column_stack([np.minimum(arc, 0.2), np.maximum(arc - 0.2, 0.0)])
target = source @ np.array([[0.8, -0.6], [0.6, 0.8]])
tsmrpm.tps_rpm(source, target)
called = time.perf_counter()
tsmrpm.tps_rpm(source, target)
print(imported - started, called - imported, time.perf_counter() - called)
"""


def first_call_cost() -> dict:
    """Seconds for `import tsmrpm` and for the first and a second `tps_rpm` in a fresh
    process: once on a machine that has never compiled the kernels (an empty numba cache,
    as after `pip install`), then once more, loading what that process cached."""
    figures = {}
    with tempfile.TemporaryDirectory() as cache:
        for prefix in ("cold_", ""):
            output = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL],
                capture_output=True,
                text=True,
                check=True,
                env={**os.environ, "NUMBA_CACHE_DIR": cache},
            ).stdout
            imported, first, second = (float(value) for value in output.split())
            figures[f"{prefix}first_call_s"] = first
    return {"import_s": imported, **figures, "second_call_s": second}


def run_perf(out_dir: Path, trials: int = 3, cases=CASES) -> dict:
    """The benchmark of record: every figure above, written to OUT_DIR/perf.json.

    Returns the figures: "registration" (the table, one dict per row), "clouds" (each cloud
    row's time against its nodes' row), "many", "first_call", "simulation", "camera", "gym"
    and "context";
    `format_perf` prints them.
    """
    started = time.perf_counter()
    registration = _on_one_core(cases)
    figures = {
        "registration": registration,
        "clouds": cloud_cost(registration),
        "many": many_throughput(),
        "first_call": first_call_cost(),
        "simulation": simulation_step_cost(trials),
        "camera": camera_cost(),
        "gym": env_steps_per_second(),
    }
    figures["context"] = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "backend": _backend_name(),
        "wall_s": time.perf_counter() - started,
    }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "perf.json").write_text(json.dumps(figures, indent=2) + "\n")
    return figures


_ONE_THREAD = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}


def _on_one_core(cases) -> list[dict]:
    """registration_table in a fresh process whose BLAS runs one thread (the NumPy reference
    and baseline would otherwise spread their larger solves over the cores)."""
    code = (
        "import json, sys; from tsmrpm_bench.diagnostics.perf import Case, registration_table; "
        "print(json.dumps(registration_table([Case(**c) for c in json.loads(sys.argv[1])])))"
    )
    output = subprocess.run(
        [sys.executable, "-c", code, json.dumps([asdict(case) for case in cases])],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **_ONE_THREAD},
    ).stdout
    return json.loads(output.strip().splitlines()[-1])


def _backend_name() -> str:
    from tsmrpm.rpm import compiled_kernels

    module = compiled_kernels(required=False)
    if module is None:
        return "numpy"
    import numba

    return f"compiled (numba {numba.__version__})"


def format_perf(figures: dict) -> str:
    """The figures of `run_perf` as text: the table, then one line per other figure."""
    header = (
        f"{'case':32s} {'baseline':>9} {'default':>8} {'x':>6} {'exhaust':>8} {'x':>5} "
        f"{'plain':>7} {'x':>5} {'distort':>8} {'x':>5} {'numpy-ref':>9} {'x':>5}"
    )
    lines = [
        "registration, median ms (x: baseline, exhaustive or reference over this; "
        "exhaustive: 0.2's default)",
        header,
    ]
    for row in figures["registration"]:
        lines.append(
            f"{row['case']:32s} {row['baseline_ms']:>9.2f} "
            f"{row['default_ms']:>8.2f} {row['baseline_over_default']:>6.1f} "
            f"{row['exhaustive_ms']:>8.2f} {row['exhaustive_over_default']:>5.1f} "
            f"{row['plain_ms']:>7.2f} {row['baseline_over_plain']:>5.1f} "
            f"{row['distortion_ms']:>8.2f} {row['baseline_over_distortion']:>5.1f} "
            f"{row['reference_default_ms']:>9.2f} {row['reference_over_default']:>5.1f}"
        )
    for section in ("clouds", "many", "first_call", "simulation", "camera", "gym", "context"):
        for name, value in figures.get(section, {}).items():
            text = f"{value:.4g}" if isinstance(value, float) else str(value)
            lines.append(f"{section}.{name:28s} {text}")
    return "\n".join(lines)
