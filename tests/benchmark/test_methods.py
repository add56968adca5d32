"""The built-in methods' plans, without the simulation: the known rope length keeps TSM-RPM's
promise on noisy observations, and changes nothing on exact ones."""

import dataclasses

import numpy as np
import pytest
from tsmrpm_bench.config import load_config
from tsmrpm_bench.methods import make_plans
from tsmrpm_bench.paper.tasks import max_gripper_distance
from tsmrpm_bench.records import Demonstration, NodeObservation
from tsmrpm_bench.trial import observe

from tests.benchmark.runs import SMOKE

STATES = range(0, 7350, 175)  # 42 states over the whole grid


@pytest.fixture(scope="module")
def demo(smoke_run):
    return Demonstration.load(smoke_run[0] / "demos" / "straighten.npz")[0]


def with_observation(config, **settings):
    """`config` with the observation model's `settings` (noise, dropped points)."""
    return dataclasses.replace(config, observation=NodeObservation(**settings))


def observed_state(config, trial_id):
    """What the trial `trial_id` of `config` observes before its first step."""
    trial = config.trial(trial_id)
    rope = config.simulation.rope
    return observe(trial, trial.state.nodes(rope.length_m, rope.segments), 0)


def _planned_distances(config, demo, method):
    distances = []
    for trial_id in STATES:
        observed = observed_state(config, trial_id)
        planned = make_plans((config.method(method),), demo, 0, observed.observation)[method]
        plan = planned.plan
        grasp = plan.grasp_of("free")
        node = grasp.index if grasp.on == "rope" else observed.node_indices[grasp.index]
        nodes = observed.nodes
        waypoints = plan.motions[0].waypoints
        distances.append(max_gripper_distance(nodes[0], nodes[node], waypoints))
    return np.array(distances)


@pytest.mark.parametrize("noise_std_m", [0.002, 0.005])
def test_tsm_rpm_with_the_known_length_never_overstretches_a_noisy_rope(demo, noise_std_m):
    config = with_observation(load_config(SMOKE), noise_std_m=noise_std_m)
    length = config.simulation.rope.length_m

    known = _planned_distances(config, demo, "tsm-rpm")
    paper = _planned_distances(config, demo, "tsm-rpm-paper")

    assert known.max() <= length
    assert (paper > length).mean() > 0.25  # the paper's version keeps the noisy polyline's length


def test_on_exact_observations_the_known_length_changes_no_plan(demo):
    config = load_config(SMOKE)
    methods = (config.method("tsm-rpm"), config.method("tsm-rpm-paper"))
    for trial_id in config.trial_ids():
        observed = observed_state(config, trial_id)
        plans = make_plans(methods, demo, 0, observed.observation)
        known, paper = plans["tsm-rpm"].plan, plans["tsm-rpm-paper"].plan
        assert known.grasp_of("free").index == paper.grasp_of("free").index
        np.testing.assert_array_equal(known.motions[0].waypoints, paper.motions[0].waypoints)
        np.testing.assert_array_equal(known.motions[0].yaws, paper.motions[0].yaws)


def test_the_observed_root_is_where_the_root_gripper_holds_it():
    config = with_observation(load_config(SMOKE), noise_std_m=0.005, drop_fraction=0.5)
    for trial_id in config.trial_ids():
        observed = observed_state(config, trial_id)
        np.testing.assert_array_equal(observed.observation.points[0], observed.nodes[0])
        assert observed.node_indices[0] == 0
        assert not np.allclose(
            observed.observation.points[1:], observed.nodes[observed.node_indices[1:]]
        )
