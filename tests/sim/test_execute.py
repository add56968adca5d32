import subprocess
import sys

import numpy as np
import pybullet as p
import pytest
from tsmrpm_bench.grid import RopeState, straightening_demo
from tsmrpm_bench.sim.execute import execute
from tsmrpm_bench.sim.scene import Scene

from tsmrpm import tps_transfer, tsm_transfer

TRAINING = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)


@pytest.fixture(scope="module")
def scene():
    with Scene() as scene:
        yield scene


def pull_free_end_to(scene, distance_m):
    """Grasp the training L's free end and pull it straight away from the root."""
    nodes = TRAINING.nodes()
    direction = nodes[-1] / np.linalg.norm(nodes[-1])
    return execute(scene, nodes, (0.0, 0.0, 0.0), 20, np.array([nodes[-1], direction * distance_m]))


def test_a_pull_to_45_cm_severs_the_rope_and_reports_it(scene):
    result = pull_free_end_to(scene, 0.45)

    assert result.status == "ok"
    assert result.severed and result.severed_frame == 1
    assert np.isfinite(result.severed_time_s)
    length = scene.config.rope.length_m
    assert length < result.max_executed_distance_m <= length + scene.config.sever_tolerance_m + 1e-3
    assert np.all(np.isfinite(result.final_nodes))


def test_a_pull_to_38_cm_does_not_sever(scene):
    result = pull_free_end_to(scene, 0.38)

    assert result.status == "ok" and not result.severed and result.severed_frame == -1
    assert result.max_executed_distance_m == pytest.approx(0.38, abs=2e-3)
    assert result.ik_max_error_m <= 1e-3
    lengths = np.linalg.norm(np.diff(result.final_nodes, axis=0), axis=1)
    np.testing.assert_allclose(lengths, 0.02, atol=1e-3)


def test_a_stretched_pull_never_produces_nan(scene):
    nodes = TRAINING.nodes()
    waypoints = np.array([nodes[-1], [0.45, 0.1], [0.0, 0.5], [-0.3, 0.3]])

    result = execute(scene, nodes, (0.0, 0.0, 0.0), 20, waypoints)

    assert result.status == "ok" and result.severed
    assert np.all(np.isfinite(result.final_nodes)) and np.all(np.isfinite(result.gripper_distances))


def test_a_waypoint_out_of_reach_ends_the_trial_as_unreachable(scene):
    nodes = TRAINING.nodes()
    # 38 cm from the root (the rope stays slack) but behind it, beyond the free arm's reach.
    result = execute(scene, nodes, (0.0, 0.0, 0.0), 20, np.array([nodes[20], [0.0, -0.38]]))

    assert result.status == "unreachable"
    assert "waypoint 1" in result.error


def test_tsm_rpm_straightens_the_fig1_rope_and_tps_rpm_severs_it(scene):
    demo = straightening_demo()
    test = RopeState(0.0, 0.0, 0.0, 0.30, 90.0).nodes()

    tsm = execute(scene, test, (0.0, 0.0, 0.0), 20, tsm_transfer(demo, test, 20).positions)
    tps = execute(
        scene, test, (0.0, 0.0, 0.0), 20, tps_transfer(demo[0], test, demo[:, 20]).positions
    )

    assert tsm.status == "ok" and not tsm.severed
    straight = np.column_stack([np.linspace(0, 0.4, 21), np.zeros(21)])
    assert np.abs(tsm.final_nodes[:, :2] - straight).max() < 0.01
    assert tps.status == "ok" and tps.severed


RUN_TRIAL = """
import numpy as np
from tsmrpm_bench.grid import RopeState, straightening_demo
from tsmrpm_bench.sim.execute import execute
from tsmrpm_bench.sim.scene import Scene
nodes = RopeState(0.1, -0.1, 30.0, 0.14, 60.0).nodes()
with Scene() as scene:
    result = execute(scene, nodes, (0.1, -0.1, np.radians(30.0)), 20, nodes[[20, 12]] + [0.0, 0.05])
print(result.final_nodes.tobytes().hex(), result.gripper_distances.tobytes().hex())
"""


def test_the_same_trial_is_bit_identical_after_other_trials_and_in_a_fresh_process(scene):
    nodes = RopeState(0.1, -0.1, 30.0, 0.14, 60.0).nodes()
    root_pose = (0.1, -0.1, np.radians(30.0))
    waypoints = nodes[[20, 12]] + [0.0, 0.05]

    first = execute(scene, nodes, root_pose, 20, waypoints)
    pull_free_end_to(scene, 0.38)  # another trial in between
    second = execute(scene, nodes, root_pose, 20, waypoints)
    blow_up_the_rope(scene)  # and one whose simulation failed
    third = execute(scene, nodes, root_pose, 20, waypoints)
    fresh = subprocess.run(
        [sys.executable, "-c", RUN_TRIAL], capture_output=True, text=True, check=True
    ).stdout.split()

    for later in (second, third):
        assert first.final_nodes.tobytes() == later.final_nodes.tobytes()
        assert first.gripper_distances.tobytes() == later.gripper_distances.tobytes()
    assert fresh == [first.final_nodes.tobytes().hex(), first.gripper_distances.tobytes().hex()]


def blow_up_the_rope(scene):
    """A trial whose rope goes non-finite, as a sim_error trial's does."""
    scene.build(TRAINING.nodes(), (0.0, 0.0, 0.0))
    p.resetBaseVelocity(scene.rope.body, [1e200, 0, 0], [0, 1e200, 0], physicsClientId=scene.client)
    for _ in range(30):
        scene.step()
    assert not np.isfinite(scene.rope.nodes()).all()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"waypoints": np.zeros((3, 4))}, "`waypoints` to have shape"),
        ({"waypoints": np.full((2, 2), np.nan)}, "`waypoints` to contain only finite"),
        ({"yaws": np.zeros(5)}, r"`yaws` to have shape \(2,\)"),
        ({"grasp_index": 0}, r"`grasp_index` in \[1, 20\]"),
        ({"nodes": np.zeros((20, 2))}, "`nodes` to have shape"),
    ],
)
def test_bad_input_raises_value_error(scene, kwargs, message):
    nodes = TRAINING.nodes()
    arguments = {
        "nodes": nodes,
        "root_pose": (0.0, 0.0, 0.0),
        "grasp_index": 20,
        "waypoints": nodes[[20, 20]],
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        execute(scene, **arguments)


def test_a_grasp_the_first_ik_refinements_miss_is_still_made(scene):
    # Trial 59 of the paper's grid: from HOME, four refinements stop 4.6 mm short of the free end.
    state = RopeState(-0.2, -0.2, -30.0, 0.18, 90.0)
    nodes = state.nodes()

    result = execute(
        scene, nodes, (-0.2, -0.2, np.radians(-30.0)), 20, nodes[-1:], [np.radians(60.0)]
    )

    assert result.status == "ok", result.error
    assert result.ik_max_error_m <= 1e-3
