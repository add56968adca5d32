"""The shipped configs' test ropes pass the library's checks of degenerate input, with room:
what `tsm_transfer`, `trace_rope` and `knot_type` would refuse, no trial of camera.toml or
loop.toml comes near (states and node observations only: no simulation, no rendering)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from tsmrpm_bench.config import load_config
from tsmrpm_bench.methods import traced
from tsmrpm_bench.trial import observe

from tests.benchmark.runs import REPO
from tsmrpm import knot_type
from tsmrpm.knot import GENERIC_TOLERANCE
from tsmrpm.tsm import MAX_SEGMENT_TO_NEAREST, ROPE_LENGTH_FACTOR

# The margin each measured worst case keeps below a threshold.
MARGIN = 2.0


def observed_curves(name):
    """The test curve TSM methods plan the first step from, for every trial of config `name`
    observed without a scene (the camera config's nodes; the loop's nodes), and its nodes."""
    config = load_config(REPO / "configs" / f"{name}.toml")
    for trial_id in config.trial_ids():
        trial = config.trial(trial_id)
        if getattr(trial.observation, "camera", "nodes") != "nodes":
            continue
        rope = trial.simulation.rope
        nodes = trial.state.nodes(rope.length_m, rope.segments)
        observation = observe(trial, nodes, 0).observation
        yield traced(observation), observation.rope_length_m, nodes


@pytest.mark.parametrize("name", ["camera", "loop"])
def test_the_configs_test_curves_are_far_from_tsm_transfers_limits(name):
    worst_order, worst_length = 1.0, 1.0
    for curve, rope_length, _ in observed_curves(name):
        lengths = np.linalg.norm(np.diff(curve, axis=0), axis=1)
        nearest = cKDTree(curve).query(curve[:-1], k=2)[0][:, 1]
        worst_order = max(worst_order, float(np.median(lengths / nearest)))
        ratio = float(lengths.sum() / rope_length)
        worst_length = max(worst_length, ratio, 1.0 / ratio)
    assert worst_order * MARGIN < MAX_SEGMENT_TO_NEAREST
    assert worst_length * MARGIN < ROPE_LENGTH_FACTOR


def test_the_loop_states_are_far_from_knot_types_limits():
    closest = np.inf  # consecutive nodes' least distance, in radii of the rope
    for _, _, nodes in observed_curves("loop"):
        radius = np.max(np.linalg.norm(nodes - nodes.mean(axis=0), axis=1))
        steps = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        closest = min(closest, float(np.min(steps) / radius))
        assert knot_type(nodes) == "unknot"  # the test ropes lie bent, not knotted
    assert closest > 1e4 * GENERIC_TOLERANCE
