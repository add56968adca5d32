import numpy as np
import pybullet as p
import pytest
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.sim.config import RopeConfig
from tsmrpm_bench.sim.rope import Rope
from tsmrpm_bench.sim.scene import Scene


@pytest.fixture
def scene():
    with Scene() as scene:
        yield scene


def build(scene, state):
    scene.build(state.nodes(), (state.p0_x_m, state.p0_y_m, np.radians(state.theta0_deg)))
    return scene.rope


@pytest.mark.parametrize(
    "state", [RopeState(0.0, 0.0, 0.0, 0.2, 90.0), RopeState(0.1, -0.2, 45.0, 0.14, 45.0)]
)
def test_rope_placed_from_an_l_reads_back_and_settles_in_place(scene, state):
    rope = build(scene, state)
    placed = rope.nodes()

    np.testing.assert_allclose(placed[:, :2], state.nodes(), atol=1e-4)
    np.testing.assert_allclose(placed[:, 2], rope.config.radius_m, atol=1e-4)
    for _ in range(int(2.0 / scene.config.time_step_s)):
        scene.step()
    settled = rope.nodes()
    lengths = np.linalg.norm(np.diff(settled, axis=0), axis=1)

    np.testing.assert_allclose(lengths, 0.02, atol=5e-4)
    assert np.linalg.norm(settled[:, :2] - state.nodes(), axis=1).max() < 2e-3


def test_spherical_joint_motors_are_weak_so_the_rope_bends_under_gravity():
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        rope = Rope.create(client, RopeConfig())
        straight = np.column_stack([np.linspace(0, 0.4, 21), np.zeros(21), np.full(21, 1.0)])
        rope.place(straight)
        anchor = p.createConstraint(
            rope.body,
            -1,
            -1,
            -1,
            p.JOINT_FIXED,
            [0, 0, 0],
            [-0.01, 0, 0],
            [0, 0, 1.0],
            physicsClientId=client,
        )
        for _ in range(240):
            p.stepSimulation(physicsClientId=client)
        hanging = rope.nodes()
        p.removeConstraint(anchor, physicsClientId=client)
    finally:
        p.disconnect(client)
    # A stiff rod would stay horizontal at z = 1; the rope sags from its held end.
    assert hanging[-1, 2] < 0.9
    np.testing.assert_allclose(np.linalg.norm(np.diff(hanging, axis=0), axis=1), 0.02, atol=1e-4)


def test_place_rejects_nodes_of_the_wrong_shape_or_spacing(scene):
    rope = build(scene, RopeState(0.0, 0.0, 0.0, 0.2, 90.0))
    with pytest.raises(ValueError, match=r"`nodes` to have shape \(21, 2\)"):
        rope.place(np.zeros((20, 2)))
    with pytest.raises(ValueError, match="spaced by 0.02"):
        rope.place(np.column_stack([np.linspace(0, 0.5, 21), np.zeros(21)]))


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"segments": 1}, "segments"),
        ({"radius_m": 0.0}, "radius_m"),
        ({"shape": "box"}, "shape"),
        ({"joint_damping": -1.0}, "joint_damping"),
        ({"inertia_scale": 0.0}, "inertia_scale"),
    ],
)
def test_rope_config_rejects_bad_values(settings, field):
    with pytest.raises(ValueError, match=rf"RopeConfig\.{field}"):
        RopeConfig(**settings)


def test_overstretch_is_beyond_the_length_by_more_than_rounding():
    rope = RopeConfig()
    straight_end = np.linalg.norm(np.sum([[0.02 * np.cos(0.1), 0.02 * np.sin(0.1)]] * 20, axis=0))
    assert straight_end != rope.length_m  # rounding: a straight rope's end is not exactly L away
    assert not rope.is_overstretched(straight_end)
    assert not rope.is_overstretched(rope.length_m)
    assert rope.is_overstretched(rope.length_m + 1e-6)
