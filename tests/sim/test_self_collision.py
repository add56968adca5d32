"""The self-colliding rope the loop task uses: it keeps its segments, hangs still when lifted,
catches on itself instead of passing through, and the longest rope PyBullet can place."""

from dataclasses import replace

import numpy as np
import pybullet as p
import pytest
from tsmrpm_bench.config import ConfigError, parse_config
from tsmrpm_bench.loop import LOOP_SIMULATION
from tsmrpm_bench.sim.config import PYBULLET_MAX_SEGMENTS, RopeConfig, SimConfig
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.sim.records import Grasp, Motion, Step
from tsmrpm_bench.sim.rope import Rope
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.tasks import crossings_from_above

ROPE = LOOP_SIMULATION.rope


def crossed_rope(rope: RopeConfig, tail_over: bool) -> np.ndarray:
    """A rope out along +x, turned back in a U, whose tail crosses the first straight part
    at about x = 0.15 m, over it or under it, with a 1 mm gap."""
    tail = rope.segments - 19
    headings = np.r_[np.zeros(12), np.linspace(0, np.pi, 7), np.full(tail, 1.25 * np.pi)]
    steps = rope.segment_length_m * np.column_stack([np.cos(headings), np.sin(headings)])
    planar = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    heights = np.full(len(planar), rope.radius_m)
    lifted = np.zeros(len(planar), bool)
    lifted[19:] = tail_over  # the tail above, or the first part under it above
    lifted[:12] = not tail_over
    heights[lifted] = 3 * rope.radius_m + 1e-3
    # Every segment keeps its length: where it rises or falls, it is shorter in the plane.
    nodes = np.column_stack([planar, heights])
    for k in range(len(nodes) - 1):
        rise = nodes[k + 1, 2] - nodes[k, 2]
        flat = np.sqrt(rope.segment_length_m**2 - rise**2)
        direction = planar[k + 1] - planar[k]
        nodes[k + 1, :2] = nodes[k, :2] + flat * direction / np.linalg.norm(direction)
    return nodes


def lift_from_under(simulation: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lay the tail under the first part, grasp the tail where it crosses under and lift it
    10 cm straight up; the rope before and after."""
    nodes = crossed_rope(simulation.rope, tail_over=False)
    with Scene(simulation) as scene:
        run = Run.start(scene, nodes, (0.0, 0.0, 0.0))
        before = run.nodes()
        (crossing,) = crossings_from_above(before)
        under = int(round(crossing[1]))
        start = before[under]
        waypoints = np.array([start + [0, 0, 0.01], start + [0, 0, 0.10]])
        step = Step(
            grasps=(Grasp("free", under, 0.0),), motions=(Motion("free", waypoints, np.zeros(2)),)
        )
        assert run.perform(step) is None
        return before, run.nodes()


def first_part_over_tail(nodes: np.ndarray) -> bool:
    """Whether the rope's first straight part still lies over its tail somewhere."""
    return any(near < 13 and not far_over for near, _, far_over in crossings_from_above(nodes))


def test_a_tail_lifted_from_under_the_rope_lying_on_it_stays_under_it():
    before, after = lift_from_under(LOOP_SIMULATION)
    # The first part lies on the tail, a rope's thickness up.
    assert before[:13, 2].max() == pytest.approx(3 * ROPE.radius_m, abs=1.5e-3)
    assert first_part_over_tail(before)
    assert after[:, 2].max() > 0.09  # lifted
    assert first_part_over_tail(after)  # it slid from under, it did not pass through


def test_lifted_three_times_faster_the_tail_passes_through_the_rope_on_it():
    _, after = lift_from_under(replace(LOOP_SIMULATION, max_tcp_speed_m_s=0.30))
    assert not first_part_over_tail(after)


def test_without_self_collision_the_tail_passes_through_the_rope_on_it():
    simulation = replace(LOOP_SIMULATION, rope=replace(ROPE, self_collision=False))
    _, after = lift_from_under(simulation)
    assert not first_part_over_tail(after)
    assert after[:13, 2].max() < 2 * ROPE.radius_m


def test_a_rope_placed_over_itself_keeps_its_segments_and_its_crossing_at_rest():
    with Scene(LOOP_SIMULATION) as scene:
        run = Run.start(scene, crossed_rope(ROPE, tail_over=True), (0.0, 0.0, 0.0))
        for _ in range(int(1.0 / LOOP_SIMULATION.time_step_s)):
            scene.step()
        nodes = run.nodes()
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    np.testing.assert_allclose(lengths, ROPE.segment_length_m, atol=1e-4)
    # Resting on the first part, the tail stays about a rope's thickness above it.
    assert 2 * ROPE.radius_m < nodes[19:, 2].max() < 3 * ROPE.radius_m + 1e-3
    assert [far_over for *_, far_over in crossings_from_above(nodes)] == [True]
    assert nodes[:12, 2].max() < ROPE.radius_m + 1e-3


def test_the_rope_lifted_by_its_end_hangs_still_with_its_segments_kept():
    nodes = np.column_stack(
        [np.arange(ROPE.segments + 1) * ROPE.segment_length_m, np.zeros(ROPE.segments + 1)]
    )
    with Scene(LOOP_SIMULATION) as scene:
        run = Run.start(scene, nodes, (0.0, 0.0, 0.0))
        end = run.nodes()[-1]
        waypoints = np.array([end + [-0.05, 0, 0.05], end + [-0.15, 0, 0.20]])
        step = Step(
            grasps=(Grasp("free", ROPE.segments, 0.0),),
            motions=(Motion("free", waypoints, np.zeros(2)),),
        )
        assert run.perform(step) is None
        speeds = []
        for _ in range(int(2.0 / LOOP_SIMULATION.time_step_s)):
            scene.step()
            speeds.append(scene.rope.nodes_and_speed()[1])
        hanging = run.nodes()
    lengths = np.linalg.norm(np.diff(hanging, axis=0), axis=1)
    np.testing.assert_allclose(lengths, ROPE.segment_length_m, atol=1e-4)
    assert hanging[-1, 2] == pytest.approx(0.20, abs=0.01)
    assert max(speeds[-30:]) < 0.005  # still after two seconds


def test_the_longest_rope_pybullet_keeps_right_is_the_longest_a_config_allows():
    client = p.connect(p.DIRECT)
    try:
        for segments in (PYBULLET_MAX_SEGMENTS, PYBULLET_MAX_SEGMENTS + 1):
            rope = Rope.create(client, RopeConfig(segments=segments))
            nodes = np.column_stack([np.arange(segments + 1) * 0.02, np.zeros(segments + 1)])
            rope.place(nodes)
            placed, speed = rope.nodes_and_speed()
            np.testing.assert_allclose(placed[:, :2], nodes, atol=1e-6)
            # At rest after placing; one segment more and PyBullet reads the base moving.
            assert (speed == 0.0) == (segments == PYBULLET_MAX_SEGMENTS)
    finally:
        p.disconnect(client)
    with pytest.raises(ConfigError, match="the pybullet engine keeps at most 31 right; mujoco"):
        parse_config({"simulation": {"rope": {"segments": PYBULLET_MAX_SEGMENTS + 1}}})
    with pytest.raises(ValueError, match="at most 31 segments"):
        Scene(SimConfig(rope=RopeConfig(segments=PYBULLET_MAX_SEGMENTS + 1)))
