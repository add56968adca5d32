"""The scripted teacher in the simulation: what each task's demonstration leaves behind."""

import numpy as np
import pytest
from tsmrpm_bench.config import task_simulation
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.paper.tasks import STRAIGHTEN_REACH
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.tasks import TASKS

CONFIG = SimConfig()


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("demos")
    return folder, {
        task: load_or_record(folder, task, 10, task_simulation(TASKS.get(task)))
        for task in TASKS.names()
        if _engine_installed(task_simulation(TASKS.get(task)).engine)
    }


def _engine_installed(engine: str) -> bool:
    """Whether the engine's package is here (MuJoCo is an extra; its task's own test checks
    its demonstration)."""
    import importlib.util

    return engine != "mujoco" or importlib.util.find_spec("mujoco") is not None


def test_straightening_ends_straight_along_the_heading_without_overstretching(demos):
    demo = demos[1]["straighten"]

    assert demo.nodes.shape == (10, 21, 3) and demo.tcp_positions.shape == (10, 3)
    reach = np.linalg.norm(demo.tcp_positions[:, :2] - demo.nodes[:, 0, :2], axis=1)
    assert reach.max() <= STRAIGHTEN_REACH * CONFIG.rope.length_m + 1e-3
    final = demo.final_nodes[:, :2]
    assert final[-1, 0] == pytest.approx(STRAIGHTEN_REACH * CONFIG.rope.length_m, abs=2e-3)
    assert np.abs(final[:, 1]).max() < 0.03  # 4 mm of slack bows the rope by about 2.4 cm
    np.testing.assert_allclose(demo.tcp_rotations[:, :, 2], np.tile([0, 0, -1], (10, 1)), atol=1e-3)


def test_winding_wraps_the_rope_a_quarter_turn_around_the_shaft(demos):
    demo = demos[1]["wind"]
    final = demo.final_nodes[:, :2]
    wind = TASKS.get("wind")
    shaft = wind.shaft_position(wind.training_state.nodes(), CONFIG)

    clearance = np.linalg.norm(final - shaft, axis=1).min()
    assert clearance >= wind.shaft_radius_m + CONFIG.rope.radius_m - 2e-3
    last = final[-1] - final[-3]
    assert np.degrees(np.arctan2(last[1], last[0])) == pytest.approx(90.0, abs=15.0)
    first = final[5] - final[0]
    assert abs(np.degrees(np.arctan2(first[1], first[0]))) < 5.0  # the near half stays put


def test_a_saved_demonstration_is_reused_and_one_of_other_settings_refused(demos):
    folder, recorded = demos
    saved = folder / "straighten.npz"
    before = saved.stat().st_mtime_ns

    again = load_or_record(folder, "straighten", 10, CONFIG)

    assert saved.stat().st_mtime_ns == before
    np.testing.assert_array_equal(again.final_nodes, recorded["straighten"].final_nodes)
    with pytest.raises(ValueError, match="other settings"):
        load_or_record(folder, "straighten", 12, CONFIG)
