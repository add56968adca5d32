"""The CPD methods, `cpd` and `tsm-cpd`: built-ins of the explicit table,
planned without the simulation, and one short run through the CLI and the report."""

import dataclasses
import shutil
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import load_config
from tsmrpm_bench.grid import TRAINING_STATE
from tsmrpm_bench.methods import METHODS, make_plans
from tsmrpm_bench.paper.tasks import max_gripper_distance
from tsmrpm_bench.records import Demonstration, Observation
from tsmrpm_bench.report import parameters_table

from tests.benchmark.runs import SMOKE
from tests.benchmark.test_methods import observed_state, with_observation
from tests.benchmark.test_sweep import read_csv
from tsmrpm import CPDConfig

STATES = range(0, 7350, 367)  # 21 states over the whole grid (367 is prime: every theta_c)
CPD_METHODS = ("cpd", "tsm-cpd")


@pytest.fixture(scope="module")
def demo(smoke_run) -> Demonstration:
    return Demonstration.load(smoke_run[0] / "demos" / "straighten.npz")[0]


def _demonstrated_yaws(demo: Demonstration) -> np.ndarray:
    return np.unwrap(np.arctan2(demo.tcp_rotations[:, 1, 0], demo.tcp_rotations[:, 0, 0]))


def test_both_methods_are_built_ins_registered_without_install_metadata():
    # An install made before any entry point was declared: a process that finds none.
    script = (
        "from importlib import metadata\n"
        "metadata.entry_points = lambda **selection: ()\n"
        "from tsmrpm_bench.methods import METHODS\n"
        "from tsmrpm_bench.tasks import TASKS\n"
        "print(sorted(METHODS.names()), TASKS.get('loop').name)\n"
    )
    found = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert found.returncode == 0, found.stderr
    assert all(f"'{name}'" in found.stdout for name in CPD_METHODS) and " loop" in found.stdout
    assert not [ep for ep in metadata.entry_points(group="tsmrpm_bench.methods")
                if ep.dist.name == "tsmrpm"]  # fmt: skip
    for name in CPD_METHODS:
        method = METHODS.get(name)
        assert type(method).__module__ == "tsmrpm_bench.cpd_methods"
        assert method.config == CPDConfig()


def test_cpd_and_tsm_cpd_share_one_cpd_registration_and_none_with_tps_rpm():
    requests = {name: METHODS.get(name).registration() for name in CPD_METHODS}

    assert requests["cpd"] == requests["tsm-cpd"]
    assert requests["cpd"] != METHODS.get("tps-rpm").registration()


def test_the_parameters_table_shows_the_cpd_settings():
    config = dataclasses.replace(load_config(SMOKE), methods=CPD_METHODS)

    settings = parameters_table(config).set_index("method")["method_settings"]

    for name in CPD_METHODS:
        assert settings[name] == f"config={CPDConfig()}"


def test_on_the_training_rope_cpd_replays_the_demonstration_and_grasps_the_free_end(demo):
    length_m = load_config(SMOKE).simulation.rope.length_m
    recorded = demo.nodes[0, :, :2]  # the rope the demonstration started from
    ideal = TRAINING_STATE.nodes(length_m, len(recorded) - 1)  # the grid's training state

    for points, tolerance_m, yaw_tolerance in [(recorded, 1e-9, 1e-9), (ideal, 0.025, 0.15)]:
        observation = Observation(points, length_m)
        plan = make_plans((METHODS.get("cpd"),), demo, 0, observation)["cpd"].plan
        grasp, motion = plan.grasp_of("free"), plan.motions[0]

        assert grasp.on == "points" and grasp.index == len(points) - 1
        np.testing.assert_allclose(motion.waypoints, demo.tcp_positions, rtol=0, atol=tolerance_m)
        np.testing.assert_allclose(
            motion.yaws, _demonstrated_yaws(demo), rtol=0, atol=yaw_tolerance
        )
    # The settled rope lies within 0.1 mm of the ideal one, yet the waypoints far from the
    # rope move by up to 2 cm: EM fits the clouds exactly, sigma^2 collapses, and with it the
    # regularisation lambda sigma^2 of CPD's M-step, so the wide kernel's weights grow large.
    assert np.abs(recorded - ideal).max() < 1e-4


def _planned(config, demo, method: str):
    """(largest planned gripper distance, grasped rope node) per state of STATES."""
    distances, nodes = [], []
    for trial_id in STATES:
        observed = observed_state(config, trial_id)
        planned = make_plans((config.method(method),), demo, 0, observed.observation)[method]
        plan = planned.plan
        grasp = plan.grasp_of("free")
        node = grasp.index if grasp.on == "rope" else observed.node_indices[grasp.index]
        rope_nodes = observed.nodes
        waypoints = plan.motions[0].waypoints
        distances.append(max_gripper_distance(rope_nodes[0], rope_nodes[node], waypoints))
        nodes.append(int(node))
    return np.array(distances), np.array(nodes)


@pytest.mark.parametrize("noise_std_m", [0.0, 0.005])
def test_tsm_cpd_never_plans_beyond_the_rope_where_cpd_does(demo, noise_std_m):
    config = with_observation(load_config(SMOKE), noise_std_m=noise_std_m)
    rope = config.simulation.rope

    tsm_distances, tsm_nodes = _planned(config, demo, "tsm-cpd")
    cpd_distances, _ = _planned(config, demo, "cpd")

    assert tsm_distances.max() <= rope.length_m
    assert np.all((tsm_nodes >= 1) & (tsm_nodes <= rope.segments))  # a rope node, not the root
    # The same registration, warped rather than mapped in tangent space, overstretches.
    assert (cpd_distances > rope.length_m).mean() > 0.25


def test_shared_and_separate_registrations_give_the_same_plans(demo):
    config = with_observation(load_config(SMOKE), noise_std_m=0.005)
    observed = observed_state(config, 2121)
    methods = tuple(config.method(name) for name in CPD_METHODS)

    together = make_plans(methods, demo, 0, observed.observation)
    for method in methods:
        name = method.name
        alone = make_plans((method,), demo, 0, observed.observation)[name].plan
        shared = together[name].plan
        np.testing.assert_array_equal(shared.motions[0].waypoints, alone.motions[0].waypoints)
        assert shared.grasp_of("free").index == alone.grasp_of("free").index


def test_cpd_methods_run_end_to_end_through_the_cli_and_the_report(smoke_run, tmp_path):
    config = tmp_path / "cpd.toml"
    config.write_text('[run]\nmethods = ["cpd", "tsm-cpd"]\ntrials = [11, 2121]\n')
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")  # the same demonstration settings

    assert main(["run", "--config", str(config), "--out", str(out), "--workers", "2"]) == 0
    assert main(["report", str(out)]) == 0

    rows = read_csv(out / "trials.csv")[1]
    assert sorted((row["method"], int(row["trial_id"])) for row in rows) == [
        ("cpd", 11), ("cpd", 2121), ("tsm-cpd", 11), ("tsm-cpd", 2121),
    ]  # fmt: skip
    failed = [(row["method"], row["status"], row["error"]) for row in rows if row["status"] != "ok"]
    assert failed == []
    assert "TSM-CPD" in (out / "table1.md").read_text()
