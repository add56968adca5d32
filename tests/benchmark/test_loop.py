"""The loop task: its rope and layout, test ropes, teacher, scores, and trials planned in 3D."""

from dataclasses import replace

import numpy as np
import pytest
from tsmrpm_bench.config import load_config, parse_config
from tsmrpm_bench.demonstration import record
from tsmrpm_bench.loop import LOOP, LOOP_SIMULATION, BentRope
from tsmrpm_bench.methods import METHODS, RegistrationRequest
from tsmrpm_bench.records import Observation
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.tasks import crossings_from_above, gripper_distance_3d
from tsmrpm_bench.trial import run_trial

from tests.benchmark.runs import REPO
from tsmrpm import RPMConfig, knot_type

ROPE = LOOP_SIMULATION.rope
LOOP_CONFIG = REPO / "configs" / "loop.toml"


@pytest.fixture(scope="module")
def config():
    return load_config(LOOP_CONFIG)


@pytest.fixture(scope="module")
def demonstration(config):
    with Scene(config.simulation) as scene:
        return record("loop", config.demo_frames, scene)


def test_the_config_takes_the_tasks_rope_and_layout_and_may_still_change_them():
    config = load_config(LOOP_CONFIG)
    assert config.simulation == LOOP_SIMULATION
    assert ROPE.self_collision and ROPE.segments == 30 and ROPE.length_m == pytest.approx(0.6)
    changed = parse_config(
        {"run": {"task": "loop"}, "simulation": {"settle_s": 0.2, "rope": {"radius_m": 0.003}}}
    )
    assert changed.simulation == replace(
        LOOP_SIMULATION, settle_s=0.2, rope=replace(ROPE, radius_m=0.003)
    )
    assert parse_config({"run": {"task": "straighten"}}).simulation == SimConfig()


def test_test_ropes_are_drawn_from_the_seed_with_every_segment_its_length(config):
    states = LOOP.states(config.grid, seed=0)
    assert len(states) == 200
    assert states[7] == LOOP.states(config.grid, seed=0)[7]
    assert states[7] != LOOP.states(config.grid, seed=1)[7]
    for state in (states[0], states[199], LOOP.training_state):
        nodes = state.nodes(ROPE.length_m, ROPE.segments)
        lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        np.testing.assert_allclose(lengths, ROPE.segment_length_m, rtol=1e-12)
        np.testing.assert_allclose(nodes[0, :2], state.root_pose[:2])
    bends = np.array([[s.bend_deg, s.second_bend_deg] for s in states])
    assert np.abs(bends).max() <= 45 and np.abs(bends).max() > 40


def test_a_bend_turns_the_rope_by_its_angle():
    nodes = BentRope(0.0, 0.0, 10.0, 0.3, 40.0).nodes(ROPE.length_m, ROPE.segments)
    first, last = np.diff(nodes[:2, :2], axis=0)[0], np.diff(nodes[-2:, :2], axis=0)[0]
    assert np.degrees(np.arctan2(first[1], first[0])) == pytest.approx(10.0, abs=0.1)
    assert np.degrees(np.arctan2(last[1], last[0])) == pytest.approx(50.0, abs=0.5)


def test_crossings_from_above_say_which_part_lies_on_top():
    # A rope along x, then back across itself at x = 0.05 going -y, 8 mm higher.
    nodes = np.array(
        [[0, 0, 0.004], [0.1, 0, 0.004], [0.1, 0.05, 0.004], [0.05, 0.05, 0.012],
         [0.05, -0.05, 0.012]]
    )  # fmt: skip
    ((near, far, far_over),) = crossings_from_above(nodes)
    assert near == pytest.approx(0.5) and far == pytest.approx(3.5) and far_over
    nodes[3:, 2] = 0.0
    assert not crossings_from_above(nodes)[0][2]
    assert crossings_from_above(nodes[:3]) == []


def test_the_gripper_distance_is_the_largest_along_the_plan_in_space():
    root = np.zeros(3)
    waypoints = np.array([[0.3, 0.0, 0.4], [0.1, 0.0, 0.0]])
    assert gripper_distance_3d(root, np.array([0.2, 0, 0]), waypoints) == pytest.approx(0.5)


def test_the_teachers_demonstration_lays_one_crossing_with_the_end_on_top(demonstration):
    assert [step.grasp_index for step in demonstration.steps] == [ROPE.segments] * 2
    for step in demonstration.steps:
        crossings = crossings_from_above(step.final_nodes)
        assert len(crossings) == 1 and crossings[0][2]
        assert knot_type(step.final_nodes) == "unknot"
    assert demonstration.steps[0].tcp_positions[0][:, 2].max() == pytest.approx(0.10, abs=2e-3)


def test_methods_register_in_the_observations_dimensions(demonstration):
    step = demonstration.steps[1]  # the rope after the loop: it crosses over itself
    observed = Observation(step.nodes[0], ROPE.length_m)
    registration = RegistrationRequest(RPMConfig(), ((0, 0),)).register(step, observed)
    assert registration.transform.dim == 3
    planar = Observation(step.nodes[0][:, :2], ROPE.length_m)
    assert RegistrationRequest(RPMConfig(), ((0, 0),)).register(step, planar).transform.dim == 2


def test_a_trial_replans_its_second_step_in_3d_and_its_rows_repeat(config, demonstration):
    trial = config.trial(0)
    methods = ("scripted", "tsm-rpm-anchored")
    with Scene(config.simulation) as scene:
        first = run_trial(trial, demonstration, scene, methods)
        again = run_trial(trial, demonstration, scene, methods)
    for outcome, repeated in zip(first, again, strict=True):
        row = outcome.row
        assert row["status"] == "ok", row["error"]
        assert row["steps_completed"] == 2 and row["looped"] and row["knot"] == "unknot"
        assert row["grasp_nodes"] == f"{ROPE.segments},{ROPE.segments}"
        # Observed anew before the second step: in space, the crossing a rope's width up.
        assert [o.nodes.shape for o in outcome.observed] == [(31, 3), (31, 3)]
        assert outcome.observed[1].nodes[:, 2].max() > 2 * ROPE.radius_m
        timing = {"registration_s", "wall_s"}
        cells = {k: v for k, v in row.items() if k not in timing}
        assert cells == {k: v for k, v in repeated.row.items() if k not in timing}


def test_planning_once_plans_the_second_step_from_the_first_observation(config, demonstration):
    once = METHODS.get("tsm-rpm-once")
    assert once.observes_once and config.method("tsm-rpm-once").anchored
    with Scene(config.simulation) as scene:
        (outcome,) = run_trial(config.trial(3), demonstration, scene, ("tsm-rpm-once",))
    assert outcome.row["status"] == "ok"
    assert outcome.observed[1] is outcome.observed[0]
    # Registered onto the rope as first seen, the second step grasps short of the end.
    first, second = outcome.row["grasp_nodes"].split(",")
    assert first == str(ROPE.segments) and second != str(ROPE.segments)


def test_a_rope_out_of_reach_ends_the_trial_in_its_first_step(config, demonstration):
    # The free arm stands 1.3 m from the rope's end: beyond its 0.91 m reach.
    simulation = replace(LOOP_SIMULATION, free_arm_base=(0.6, 1.3, -np.pi / 2))
    far = replace(config.trial(0), simulation=simulation)
    with Scene(simulation) as scene:
        (outcome,) = run_trial(far, demonstration, scene, ("scripted",))
    row = outcome.row
    assert row["status"] == "unreachable"
    assert row["steps_completed"] == 0 and row["looped"] is None
    assert LOOP.reward(row) == -50.0
    assert len(outcome.execution.step_records) == 1  # the second step was not attempted


def test_the_loop_environment_gives_the_sweeps_row_for_a_method_as_policy(config, demonstration):
    import gymnasium
    from tsmrpm_bench.envs import MethodPolicy

    env = gymnasium.make("tsmrpm/Loop-v1").unwrapped
    try:
        episode = MethodPolicy(env, "tsm-rpm-anchored").episode({"state": 3})
    finally:
        env.close()
    assert env.observation_space["rope"]["points"].shape == (31, 3)
    with Scene(config.simulation) as scene:
        (outcome,) = run_trial(config.trial(3), demonstration, scene, ("tsm-rpm-anchored",))
    timing = {"registration_s", "wall_s"}
    assert {k: v for k, v in episode.row.items() if k not in timing} == {
        k: v for k, v in outcome.row.items() if k not in timing
    }
    assert outcome.row["looped"] and not outcome.row["overstretched"]
    assert LOOP.reward(outcome.row) == 10.0
    assert LOOP.reward({**outcome.row, "severed": True}) == 0.0
    assert LOOP.reward({"looped": None}) == -50.0
