"""How often TPS-RPM (or CPD) maps the training rope onto a test rope the right way round.

A registration is good when the training rope's root and free end land (row argmax of the
correspondence) within one node of the test rope's root and free end, and the argmax never
steps back along the test rope by more than one node as it walks the training rope (no fold).
Because TSM-RPM's Eq. (13) reuses this correspondence, a fold or a flip spoils both methods.
The variant "cpd" reads CPD's posteriors the same way (the `cpd` and `tsm-cpd` methods);
its `objective` is empty (NaN): CPD minimises no Eq. (1).
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict

import numpy as np
import pandas as pd
from tsmrpm_bench.grid import TRAINING_STATE, StateGrid

from tsmrpm import CPDConfig, RPMConfig, cpd, tps_rpm

# name -> (settings, known correspondences); "plain" is the paper's algorithm as written,
# "cpd" non-rigid CPD with its defaults (which takes no known correspondences).
VARIANTS: dict[str, tuple[RPMConfig | CPDConfig, list[tuple[int, int]] | None]] = {
    "default": (RPMConfig(), None),
    "root-anchored": (RPMConfig(), [(0, 0)]),
    "plain": (RPMConfig(affine_regularization=0.0, rotation_starts=1), None),
    "cpd": (CPDConfig(), None),
}


def ends_and_order(correspondence: np.ndarray, tolerance_nodes: int = 1) -> tuple[bool, bool]:
    """(ends_right, no_fold) of an (N, N') correspondence between two root-first ropes."""
    best = np.argmax(correspondence, axis=1)
    return matched_in_order(best, correspondence.shape[1] - 1, tolerance_nodes)


def matched_in_order(best: np.ndarray, last: int, tolerance_nodes: int = 1) -> tuple[bool, bool]:
    """(ends_right, no_fold) of the test-rope node (0 .. `last`) each training node matched."""
    ends_right = bool(best[0] <= tolerance_nodes and best[-1] >= last - tolerance_nodes)
    no_fold = bool(np.all(np.diff(best) >= -tolerance_nodes))
    return ends_right, no_fold


def evaluate_state(grid: StateGrid, trial_id: int, variant: str) -> dict:
    """Register the training rope onto state `trial_id` of `grid`; one row of results."""
    state = grid.state(trial_id)
    config, fixed_pairs = VARIANTS[variant]
    started = time.perf_counter()
    if isinstance(config, CPDConfig):
        correspondence = cpd(TRAINING_STATE.nodes(), state.nodes(), config).correspondence
        objective = float("nan")
    else:
        registration = tps_rpm(
            TRAINING_STATE.nodes(), state.nodes(), config, fixed_pairs=fixed_pairs
        )
        correspondence, objective = registration.correspondence, registration.objective
    elapsed = time.perf_counter() - started
    ends_right, no_fold = ends_and_order(correspondence)
    return {
        "trial_id": trial_id,
        "variant": variant,
        **asdict(state),
        "good": ends_right and no_fold,
        "ends_right": ends_right,
        "no_fold": no_fold,
        "objective": objective,
        "registration_s": elapsed,
    }


def evaluate_observed(config, trial_id: int, scene) -> list[dict]:
    """Register the training rope onto what trial `trial_id` of `config` observes (a camera's
    cloud, or the nodes), as TPS-RPM does, and onto the rope traced in a cloud, as TSM-RPM
    does; each registration is good as on the nodes, a cloud point counting as the rope node
    nearest it. One row per registration; a trial whose camera sees none of the rope is one
    row, not good."""
    from tsmrpm_bench.camera import Unobserved
    from tsmrpm_bench.trial import first_observation

    trial = config.trial(trial_id)
    rope = trial.simulation.rope
    nodes = trial.state.nodes(rope.length_m, rope.segments)
    try:
        observed = first_observation(trial, nodes, scene)
    except Unobserved:
        return [{"trial_id": trial_id, "setting": trial.setting, "target": "unobserved",
                 "points": 0, "good": False, "ends_right": False, "no_fold": False}]  # fmt: skip
    observation = observed.observation
    training = TRAINING_STATE.nodes(rope.length_m, rope.segments)
    targets = {"onto the observation": (observation.points, observed.node_indices)}
    if observation.rope is not None:
        targets["onto the traced rope"] = (observation.rope, np.arange(len(observation.rope)))
    rows = []
    for target, (points, node_of) in targets.items():
        registration = tps_rpm(training, points, config.registration)
        best = node_of[np.argmax(registration.correspondence, axis=1)]
        ends_right, no_fold = matched_in_order(best, rope.segments)
        rows.append({
            "trial_id": trial_id,
            "setting": trial.setting,
            "target": target,
            "points": len(points),
            "good": ends_right and no_fold,
            "ends_right": ends_right,
            "no_fold": no_fold,
        })  # fmt: skip
    return rows


def measure_observed(config, trial_ids: list[int]) -> pd.DataFrame:
    """`evaluate_observed` of every trial in `trial_ids`, in order, in one scene."""
    from tsmrpm_bench.engines import open_scene

    rows: list[dict] = []
    with open_scene(config.simulation) as scene:
        for trial_id in trial_ids:
            rows.extend(evaluate_observed(config, trial_id, scene))
    return pd.DataFrame(rows)


def _evaluate_chunk(args) -> list[dict]:
    grid, trial_ids, variant = args
    return [evaluate_state(grid, trial_id, variant) for trial_id in trial_ids]


def measure(
    grid: StateGrid,
    variants: list[str],
    every: int = 1,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """Rows for the states of `grid` whose trial id is a multiple of `every`, and each
    variant, in trial_id order; `progress(done, total)` is called as registrations finish.

    The rows do not depend on `workers`: each state is registered independently.
    """
    unknown = set(variants) - set(VARIANTS)
    if unknown:
        raise ValueError(f"Expected `variants` among {sorted(VARIANTS)}, got {sorted(unknown)}.")
    trial_ids = list(range(0, len(grid), every))
    chunks = [
        (grid, trial_ids[start : start + 64], variant)
        for variant in variants
        for start in range(0, len(trial_ids), 64)
    ]
    total = len(trial_ids) * len(variants)
    rows: list[dict] = []

    def collect(results) -> None:
        for chunk in results:
            rows.extend(chunk)
            if progress is not None:
                progress(len(rows), total)

    if workers > 1:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            collect(pool.map(_evaluate_chunk, chunks))
    else:
        collect(map(_evaluate_chunk, chunks))
    return pd.DataFrame(rows)


def summarize(rows: pd.DataFrame) -> pd.DataFrame:
    """Rate of good registrations per variant, overall and per corner angle theta_c."""
    per_angle = rows.pivot_table(
        index="variant", columns="theta_c_deg", values="good", aggfunc="mean"
    )
    per_angle.columns = [f"theta_c={angle:g}" for angle in per_angle.columns]
    overall = rows.groupby("variant").agg(
        states=("good", "size"),
        good=("good", "mean"),
        ends_right=("ends_right", "mean"),
        no_fold=("no_fold", "mean"),
        median_registration_s=("registration_s", "median"),
    )
    return overall.join(per_angle)
