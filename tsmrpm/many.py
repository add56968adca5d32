"""Many registrations at once: one source against many targets, or many pairs, on all cores."""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from tsmrpm._validation import as_config, as_points
from tsmrpm.rpm import Registration, RPMConfig, tps_rpm


def tps_rpm_many(
    sources,
    targets: Sequence,
    config: RPMConfig = RPMConfig(),
    fixed_pairs=None,
    workers: int | None = None,
) -> list[Registration]:
    """`tps_rpm` of each pair, in threads; the same results as calling it pair by pair.

    Parameters
    ----------
    sources : (N, n) array, or sequence of (N_k, n) arrays
        One source registered onto every target (its TPS set-up is then computed once), or one
        source per target.
    targets : sequence of (N'_k, n) arrays
        The clouds to register onto.
    config : RPMConfig
        The same settings for every registration.
    fixed_pairs : sequence of (i, j), optional
        Known correspondences, the same for every registration (see `tps_rpm`).
    workers : int, optional
        Threads to use; default the number of CPUs. The compiled backend releases the GIL for
        the annealing, which is nearly all of a registration's time, so the threads run on all
        cores; with ``backend="numpy"`` they mostly take turns.

    Returns
    -------
    list of Registration
        In the order of `targets`. Each registration is computed exactly as by one call of
        `tps_rpm`, whatever the number of workers.
    """
    config = as_config(config, RPMConfig)
    targets = [as_points(t, f"targets[{k}]") for k, t in enumerate(_as_list(targets, "targets"))]
    if _is_one_cloud(sources):
        source = as_points(sources, "sources")
        pairs = [(source, target) for target in targets]
    else:
        sources = _as_list(sources, "sources")
        if len(sources) != len(targets):
            raise ValueError(
                f"Expected one source or one per target, got {len(sources)} sources for "
                f"{len(targets)} targets."
            )
        sources = [as_points(s, f"sources[{k}]") for k, s in enumerate(sources)]
        pairs = list(zip(sources, targets, strict=True))
    if workers is None:
        workers = os.cpu_count() or 1
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"Expected `workers` to be a positive integer, got {workers!r}.")

    def register(pair):
        return tps_rpm(pair[0], pair[1], config, fixed_pairs)

    if workers == 1 or len(pairs) <= 1:
        return [register(pair) for pair in pairs]
    with ThreadPoolExecutor(max_workers=min(workers, len(pairs))) as pool:
        return list(pool.map(register, pairs))


def _as_list(clouds, name: str) -> list:
    try:
        return list(clouds)
    except TypeError:
        raise ValueError(
            f"Expected `{name}` to be a sequence of point clouds, got {type(clouds).__name__}."
        ) from None


def _is_one_cloud(sources) -> bool:
    if isinstance(sources, np.ndarray):
        return sources.ndim == 2
    try:
        return np.asarray(sources).ndim == 2
    except ValueError:  # ragged: a sequence of clouds of different sizes
        return False
