"""TPS-RPM onto point clouds, and the default's pruning of its rotation starts."""

from pathlib import Path

import numpy as np
import pytest
from ropes import l_rope

from tsmrpm import RPMConfig, tps_rpm

EXHAUSTIVE = RPMConfig(start_pruning=(), balance_cloud=False, thin_cloud=0.0)


def along(nodes, arc):
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    return np.column_stack([np.interp(arc, cumulative, axis) for axis in nodes.T])


def grid_like_rope(rng):
    """A test L of the paper's kind: a first side of 15 to 25 cm, a corner of 45 to 135
    degrees, turned and moved."""
    return l_rope(
        first_side=rng.uniform(0.15, 0.25),
        corner_deg=rng.uniform(45.0, 135.0),
        heading_deg=rng.uniform(-30.0, 30.0),
        root=rng.uniform(-0.05, 0.05, 2),
    )


def cloud_of(rope, rng, points, even=True, noise=0.0015):
    arc = np.linspace(0.0, 0.4, points) if even else rng.uniform(0.0, 0.4, points)
    cloud = along(rope, arc)
    return cloud + rng.normal(0.0, noise, cloud.shape)


@pytest.mark.parametrize("even", [True, False])
def test_the_training_ends_land_on_the_cloud_ropes_ends(even):
    rng = np.random.default_rng(3 if even else 4)
    source = l_rope()
    for _ in range(8):
        truth = grid_like_rope(rng)
        cloud = cloud_of(truth, rng, int(rng.integers(100, 501)), even=even)

        warped = tps_rpm(source, cloud).transform(source)

        errors = np.linalg.norm(warped - truth, axis=1)
        assert max(errors[0], errors[-1]) < 0.015


def test_an_uneven_cloud_does_not_drag_the_rope_towards_its_dense_half():
    # The first 15 cm are sampled ten times as densely as the rest.
    rng = np.random.default_rng(7)
    source = l_rope()
    truth = l_rope(first_side=0.22, corner_deg=100.0)
    arc = np.concatenate([rng.uniform(0.0, 0.15, 300), rng.uniform(0.15, 0.4, 50)])
    cloud = along(truth, arc) + rng.normal(0.0, 0.0015, (350, 2))

    balanced = np.linalg.norm(tps_rpm(source, cloud).transform(source) - truth, axis=1)
    unbalanced = tps_rpm(source, cloud, RPMConfig(balance_cloud=False)).transform(source)

    assert np.sqrt(np.mean(balanced**2)) < 0.006
    assert np.sqrt(np.mean(np.linalg.norm(unbalanced - truth, axis=1) ** 2)) > 0.01


def test_thinning_moves_a_cloud_registration_by_millimetres():
    rng = np.random.default_rng(11)
    source = l_rope()
    moves = []
    for _ in range(6):
        cloud = cloud_of(grid_like_rope(rng), rng, int(rng.integers(100, 501)), even=False)

        thinned = tps_rpm(source, cloud).transform(source)
        whole = tps_rpm(source, cloud, RPMConfig(thin_cloud=0.0)).transform(source)
        moves.append(np.linalg.norm(thinned - whole, axis=1).max())

    assert np.median(moves) < 0.004 and np.sum(np.array(moves) < 0.005) >= 5


def test_a_cloud_keeps_its_correspondence_shape_and_known_pairs():
    rng = np.random.default_rng(5)
    source = l_rope()
    truth = grid_like_rope(rng)
    cloud = cloud_of(truth, rng, 300)
    root = int(np.argmin(np.linalg.norm(cloud - truth[0], axis=1)))

    registration = tps_rpm(source, cloud, fixed_pairs=[(0, root)])

    assert registration.correspondence.shape == (21, 300)
    assert registration.correspondence[0, root] == pytest.approx(1.0)
    assert registration.correspondence[:, root].sum() == pytest.approx(1.0)
    np.testing.assert_allclose(registration.transform(source[:1]), cloud[[root]], atol=1e-3)


def test_the_numpy_reference_matches_on_clouds():
    rng = np.random.default_rng(9)
    source = l_rope()
    cloud = cloud_of(grid_like_rope(rng), rng, 250, even=False)

    compiled = tps_rpm(source, cloud, RPMConfig(backend="compiled"))
    reference = tps_rpm(source, cloud, RPMConfig(backend="numpy"))

    assert compiled.start == reference.start
    np.testing.assert_allclose(compiled.transform(source), reference.transform(source), atol=1e-9)
    np.testing.assert_allclose(compiled.correspondence, reference.correspondence, atol=1e-9)


@pytest.mark.parametrize("fixed_pairs", [None, [(0, 0)]])
def test_pruned_starts_give_the_registration_of_running_every_start(fixed_pairs):
    rng = np.random.default_rng(2)
    source = l_rope()
    for _ in range(12):
        target = grid_like_rope(rng)

        pruned = tps_rpm(source, target, fixed_pairs=fixed_pairs)
        every = tps_rpm(source, target, RPMConfig(start_pruning=()), fixed_pairs=fixed_pairs)

        np.testing.assert_allclose(pruned.transform(source), every.transform(source), atol=1e-12)
        assert pruned.objective == pytest.approx(every.objective, rel=1e-9)


def test_a_target_too_small_to_carry_the_rope_is_refused():
    with pytest.raises(ValueError, match="`target` to have at least 3 points"):
        tps_rpm(l_rope(), np.array([[0.1, 0.1]]))
    with pytest.raises(ValueError, match="`target` to have at least 4 points"):
        tps_rpm(np.random.default_rng(0).normal(size=(10, 3)) * 0.1, np.zeros((3, 3)))


@pytest.mark.parametrize(
    "stages",
    [[(0.0, 0.1)], [(0.01, -0.5)], [(0.01,)], [0.01], "fast", [(float("nan"), 0.0)]],
)
def test_bad_start_pruning_is_refused_naming_it(stages):
    with pytest.raises(ValueError, match="start_pruning"):
        RPMConfig(start_pruning=stages)


def test_start_pruning_given_as_lists_is_the_same_setting():
    config = RPMConfig(start_pruning=[[0.04, 0.05], [0.0015, 0]])

    assert config == RPMConfig()
    assert hash(config) == hash(RPMConfig())


def test_a_pruning_stage_past_the_schedule_is_left_out():
    config = RPMConfig(start_pruning=((0.04, 0.05), (1e-9, 0.0)))

    assert config.pruning_steps() == [(4, 0.05)]
    assert RPMConfig().pruning_steps() == [(4, 0.05), (49, 0.0)]


def test_the_exhaustive_setting_gives_version_0_2s_registrations():
    # Made by tsmrpm 0.2.0's default from these clouds: 21 nodes, 150 and 400 noisy points.
    saved = np.load(Path(__file__).parent / "data" / "registrations-0.2.npz")
    source = saved["source"]
    for k in range(3):
        for name, fixed_pairs in (("free", None), ("root", [(0, 0)])):
            registration = tps_rpm(source, saved[f"target_{k}"], EXHAUSTIVE, fixed_pairs)

            # Equal to the last bit on the machine that made them; other CPUs round the
            # compiled sums in another order.
            np.testing.assert_allclose(
                registration.transform(source), saved[f"warped_{k}_{name}"], rtol=0, atol=1e-12
            )
            np.testing.assert_allclose(
                registration.correspondence,
                saved[f"correspondence_{k}_{name}"],
                rtol=0,
                atol=1e-12,
            )
