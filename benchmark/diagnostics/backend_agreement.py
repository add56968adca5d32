"""How far the compiled annealing is from the NumPy reference on the paper's grid states.

For each state: the largest difference of the correspondences and of the warped training rope
between ``RPMConfig(backend="compiled")`` and ``backend="numpy"``, and whether the winning
start agrees. The benchmark rows stay the same when these are at rounding level.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from tsmrpm_bench.grid import PAPER_GRID, TRAINING_STATE

from tsmrpm import RPMConfig, tps_rpm


def agreement(states: int = 100, config: RPMConfig = RPMConfig(), fixed_pairs=None) -> dict:
    """Largest differences over `states` grid states spread over the grid, and the number of
    states whose winning start differs."""
    train = TRAINING_STATE.nodes()
    ids = np.linspace(0, len(PAPER_GRID) - 1, states).astype(int)
    worst_match = worst_warp = 0.0
    start_changes = 0
    for trial_id in ids:
        test = PAPER_GRID.state(int(trial_id)).nodes()
        fast = tps_rpm(train, test, replace(config, backend="compiled"), fixed_pairs)
        reference = tps_rpm(train, test, replace(config, backend="numpy"), fixed_pairs)
        worst_match = max(
            worst_match, float(np.abs(fast.correspondence - reference.correspondence).max())
        )
        worst_warp = max(
            worst_warp,
            float(np.abs(fast.transform(train) - reference.transform(train)).max()),
        )
        start_changes += int(fast.start != reference.start)
    return {
        "states": int(states),
        "max_correspondence_difference": worst_match,
        "max_warp_difference_m": worst_warp,
        "start_changes": start_changes,
    }
