"""The overhand task: its rope and layout, test ropes, teacher (a trefoil that holds once both
arms let go), scores, two-arm plans, and trials on MuJoCo."""

from dataclasses import replace

import numpy as np
import pytest
from tsmrpm_bench.config import load_config
from tsmrpm_bench.demonstration import record
from tsmrpm_bench.methods import METHODS, clamped_node, held_nodes
from tsmrpm_bench.overhand import (
    BRIDGE_NODE,
    OVERHAND,
    OVERHAND_SIMULATION,
    PULL_APART_M,
    REST_S,
    planned_stretch,
)
from tsmrpm_bench.records import Demonstration, Observation
from tsmrpm_bench.sim.records import Grasp, Motion, Step
from tsmrpm_bench.trial import run_trial

from tests.benchmark.runs import REPO
from tsmrpm import knot_type

ROPE = OVERHAND_SIMULATION.rope
END = ROPE.segments


@pytest.fixture(scope="module")
def config():
    return load_config(REPO / "configs" / "overhand.toml")


@pytest.fixture(scope="module")
def scene(config):
    pytest.importorskip("mujoco")
    from tsmrpm_bench.engines import open_scene

    with open_scene(config.simulation) as opened:
        yield opened


@pytest.fixture(scope="module")
def demonstration(config, scene):
    return record("overhand", config.demo_frames, scene)


def test_the_config_takes_the_tasks_rope_and_layout_on_mujoco(config):
    assert config.simulation == OVERHAND_SIMULATION
    assert config.simulation.engine == "mujoco"
    assert ROPE.segments == 60 and ROPE.self_collision and ROPE.length_m == pytest.approx(0.6)
    assert config.task == "overhand" and config.trial_count() == 200


def test_test_ropes_are_drawn_from_the_seed_with_every_segment_its_length(config):
    states = OVERHAND.states(config.grid, seed=0)
    assert len(states) == 200
    assert states[5] == OVERHAND.states(config.grid, seed=0)[5]
    assert states[5] != OVERHAND.states(config.grid, seed=1)[5]
    for state in (states[0], states[199], OVERHAND.training_state):
        nodes = state.nodes(ROPE.length_m, ROPE.segments)
        lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        np.testing.assert_allclose(lengths, ROPE.segment_length_m, rtol=1e-12)
    bends = np.array([[s.bend_deg, s.second_bend_deg] for s in states])
    assert np.abs(bends).max() <= 20 and np.abs(bends).max() > 18


def test_the_teachers_steps_move_both_arms_and_end_free():
    loop, tuck, pull, rest = OVERHAND.teacher(10, OVERHAND_SIMULATION)
    assert [m.arm for m in loop.motions] == ["free"]
    assert tuck.releases == ("root",) and tuck.grasps == (Grasp("root", BRIDGE_NODE, 0.0, True),)
    assert [m.arm for m in tuck.motions] == ["free", "root"]
    assert tuck.motions[1].waypoints[:, 2].max() == pytest.approx(0.06)  # the bridge
    free, root = pull.motions[0].waypoints, pull.motions[1].waypoints
    assert np.linalg.norm(free[-1, :2] - root[-1, :2]) == pytest.approx(PULL_APART_M)
    assert rest == Step(releases=("root", "free"), settle_s=REST_S) and rest.frames == 0


def test_the_planned_stretch_is_against_the_rope_between_the_held_nodes():
    nodes = np.column_stack([np.arange(61) * 0.01, np.zeros(61), np.zeros(61)])
    # The root arm holds node 20, the free arm node 50: 30 cm between them; drawn 40 cm apart.
    step = Step(
        grasps=(Grasp("root", 20, 0.0), Grasp("free", 50, 0.0)),
        motions=(Motion("free", np.array([[0.6, 0.0, 0.0]]), np.zeros(1)),),
    )
    distance, ratio, excess = planned_stretch([step], [nodes], ROPE)
    assert distance == pytest.approx(0.4) and ratio == pytest.approx(4 / 3)
    assert excess == pytest.approx(0.1)


def test_the_teachers_demonstration_ties_a_trefoil_that_holds_once_let_go(demonstration):
    steps = demonstration.steps
    assert len(steps) == 4
    # Each step's record carries both moving arms.
    assert [len(step.tcp_positions) for step in steps] == [1, 2, 2, 0]
    assert held_nodes(demonstration, 1) == {"root": BRIDGE_NODE, "free": END}
    # TSM-RPM integrates its predicted rope from the clamped node: the bridge in the tuck.
    assert [clamped_node(demonstration, k) for k in range(4)] == [0, BRIDGE_NODE, 0, 0]
    assert knot_type(steps[0].final_nodes) == "unknot"
    assert knot_type(steps[2].final_nodes) == "trefoil"  # held by both arms
    assert knot_type(demonstration.final_nodes) == "trefoil"  # after both let go and 1 s rest


def test_a_trials_row_repeats_and_every_method_plans_both_arms(config, demonstration, scene):
    trial = config.trial(1)
    methods = ("scripted", "tps-rpm-anchored")
    first = run_trial(trial, demonstration, scene, methods)
    (again,) = run_trial(trial, demonstration, scene, ("scripted",))
    for outcome in first:
        row = outcome.row
        assert row["status"] == "ok", row["error"]
        assert row["tied"] and row["knot"] == "trefoil" and row["steps_completed"] == 4
        assert row["failed_step"] is None and not row["severed"] and not row["overstretched"]
        assert [len(plan.motions) for plan in outcome.plans] == [1, 2, 2, 0]
        assert outcome.plans[1].grasps[0].arm == "root"
        assert outcome.plans[3].settle_s == REST_S
        assert [o.nodes.shape for o in outcome.observed] == [(61, 3)] * 4
    timing = {"registration_s", "wall_s"}
    cells = {k: v for k, v in first[0].row.items() if k not in timing}
    assert cells == {k: v for k, v in again.row.items() if k not in timing}


def test_tsm_rpm_moves_each_gripper_with_the_node_it_holds(demonstration):
    # On the training rope as it lay before the pull: both grippers start on their nodes (at
    # the demonstration's offset of its TCP from the node, under a mm), and are never planned
    # farther apart than the rope between them.
    step = demonstration.steps[2]
    observation = Observation(step.nodes[0], ROPE.length_m)
    tsm = METHODS.get("tsm-rpm-anchored")
    request = tsm.registration_for(observation)
    plan = tsm.plan(demonstration, 2, observation, request.register(step, observation))
    assert {g.arm: g.index for g in plan.grasps} == {"root": 0, "free": END}
    free, root = (m.waypoints for m in plan.motions)
    np.testing.assert_allclose(free[0], step.tcp_positions[0, 0], atol=1e-9)
    np.testing.assert_allclose(root[0], step.tcp_positions[1, 0], atol=1e-9)
    np.testing.assert_allclose(free[0], step.nodes[0, END], atol=1e-3)
    assert np.linalg.norm(free - root, axis=1).max() <= ROPE.length_m
    # Where the teacher's arms went (to the few mm the rope trails the grippers).
    np.testing.assert_allclose(free[-1], step.tcp_positions[0, -1], atol=0.01)
    np.testing.assert_allclose(root[-1], step.tcp_positions[1, -1], atol=0.01)


def test_a_failing_step_ends_the_trial_with_its_status(config, demonstration):
    pytest.importorskip("mujoco")
    from tsmrpm_bench.engines import open_scene

    # The free arm stands 1.3 m from the rope's end: beyond its reach.
    simulation = replace(OVERHAND_SIMULATION, free_arm_base=(0.6, 1.3, -np.pi / 2))
    far = replace(config.trial(0), simulation=simulation)
    with open_scene(simulation) as scene:
        (outcome,) = run_trial(far, demonstration, scene, ("scripted",))
    row = outcome.row
    assert row["status"] == "unreachable"
    assert row["steps_completed"] == 0 and row["failed_step"] == 0 and row["tied"] is None
    assert OVERHAND.reward(row) == -50.0
    assert len(outcome.execution.step_records) == 1


def test_a_step_without_a_motion_is_planned_without_a_registration(demonstration):
    rest = Demonstration("overhand", demonstration.steps[3:])
    observation = Observation(demonstration.steps[3].final_nodes, ROPE.length_m)
    from tsmrpm_bench.methods import make_plans

    methods = tuple(METHODS.get(name) for name in ("scripted", "tps-rpm-anchored"))
    for planned in make_plans(methods, rest, 0, observation).values():
        assert planned.error is None and planned.plan.releases == ("root", "free")
        assert planned.plan.grasps == () and planned.plan.motions == ()


def test_the_reports_step_figure_draws_a_step_that_only_lets_go(config, demonstration, tmp_path):
    from tsmrpm_bench.report.replays import steps_figure

    path, caption = steps_figure(1, ["scripted"], config, demonstration, tmp_path / "steps.png")
    assert path.exists() and "Trial 1" in caption


def test_a_saved_demonstration_keeps_each_steps_own_settling(demonstration, tmp_path):
    path = tmp_path / "overhand.npz"
    demonstration.save(path, {"task": "overhand"})
    loaded, settings = Demonstration.load(path)
    assert settings == {"task": "overhand"}
    assert [s.step.settle_s for s in loaded.steps] == [None, None, None, REST_S]
    assert [len(s.step.motions) for s in loaded.steps] == [1, 2, 2, 0]
    np.testing.assert_array_equal(loaded.final_nodes, demonstration.final_nodes)


def test_a_step_that_severs_the_rope_ends_the_trial_there(config, demonstration, scene):
    # A method whose tuck sends the bridge 2 m up: the root arm pulls the rope apart.
    from dataclasses import dataclass

    from tsmrpm_bench.methods import Scripted

    @dataclass(frozen=True)
    class FarBridge(Scripted):
        name: str = "far-bridge"

        def plan(self, demonstration, step, observation, registration):
            plan = super().plan(demonstration, step, observation, registration)
            if step != 1:
                return plan
            free, root = plan.motions
            raised = root.waypoints.copy()
            raised[1:, 2] = 2.0
            return replace(plan, motions=(free, replace(root, waypoints=raised)))

    trial = replace(config.trial(1), methods=(FarBridge(),))
    (outcome,) = run_trial(trial, demonstration, scene)
    row = outcome.row
    assert row["status"] == "ok" and row["severed"] and row["severed_step"] == 1
    assert row["steps_completed"] == 1 and row["failed_step"] == 1
    # The plan overstretches the rope too: both cost the reward.
    assert row["tied"] is False and row["overstretched"] and OVERHAND.reward(row) == -20.0
    assert len(outcome.plans) == 2 and len(outcome.execution.step_records) == 2


def test_the_replanning_teacher_finds_the_bridge_on_the_looped_rope(demonstration):
    from tsmrpm_bench.overhand import OVER_NODE, bridge_nodes

    looped = demonstration.steps[0].final_nodes
    assert bridge_nodes(looped) == (BRIDGE_NODE, OVER_NODE)  # the teacher's, on its rope
    with pytest.raises(ValueError, match="crosses nowhere"):
        bridge_nodes(demonstration.steps[0].nodes[0])  # the straight rope
    teacher = METHODS.get("overhand-teacher")
    plan = teacher.plan(demonstration, 1, Observation(looped, ROPE.length_m), None)
    assert plan.releases == ("root",) and [m.arm for m in plan.motions] == ["free", "root"]
    assert [(g.arm, g.index, g.on) for g in plan.grasps] == [("root", BRIDGE_NODE, "rope")]
