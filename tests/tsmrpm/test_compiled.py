"""The compiled annealing against the NumPy reference, and many registrations against one."""

import dataclasses

import numpy as np
import pytest

from tests.tsmrpm.ropes import l_rope, random_curve, rotation_2d
from tsmrpm import RPMConfig, tps_rpm, tps_rpm_many

pytest.importorskip("numba")

PLAIN = RPMConfig(affine_regularization=0.0, rotation_starts=1)


def _grid_like_state(rng):
    """A random L of the paper's grid, rotated, moved and with its nodes permuted."""
    rope = l_rope(
        first_side=rng.uniform(0.1, 0.3),
        corner_deg=rng.uniform(30.0, 180.0),
        heading_deg=rng.uniform(-180.0, 180.0),
        root=rng.uniform(-0.1, 0.1, 2),
    )
    return rope[rng.permutation(len(rope))]


def _both(source, target, config, fixed_pairs=None):
    fast = tps_rpm(source, target, dataclasses.replace(config, backend="compiled"), fixed_pairs)
    reference = tps_rpm(source, target, dataclasses.replace(config, backend="numpy"), fixed_pairs)
    return fast, reference


def _assert_same(fast, reference, source, atol=1e-9):
    np.testing.assert_allclose(fast.correspondence, reference.correspondence, rtol=0, atol=atol)
    np.testing.assert_allclose(
        fast.transform(source), reference.transform(source), rtol=0, atol=atol
    )
    probe = source + 0.01
    np.testing.assert_allclose(fast.transform(probe), reference.transform(probe), atol=atol)
    assert fast.start == reference.start
    assert fast.n_iter == reference.n_iter
    np.testing.assert_allclose(fast.objective, reference.objective, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(fast.bending_energy, reference.bending_energy, rtol=1e-7)


def test_default_config_matches_the_reference_on_random_grid_states():
    rng = np.random.default_rng(12)
    source = l_rope()
    for _ in range(6):
        target = _grid_like_state(rng)
        _assert_same(*_both(source, target, RPMConfig()), source)


def test_anchored_uneven_and_normalised_registrations_match_the_reference():
    rng = np.random.default_rng(3)
    source = l_rope()
    target = l_rope(corner_deg=120.0) @ rotation_2d(0.7).T
    _assert_same(*_both(source, target, RPMConfig(), fixed_pairs=[(0, 0)]), source)
    shorter = _grid_like_state(rng)[:15]
    _assert_same(*_both(source, shorter, RPMConfig()), source)
    big = 1e3 * source
    _assert_same(*_both(big, 1e3 * target, RPMConfig(normalize=True)), big, atol=1e-6)


def test_3d_registrations_match_the_reference():
    rng = np.random.default_rng(5)
    source = random_curve(rng, 15, dim=3)
    angle = 0.5
    rotation = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    target = (source + 0.01 * rng.normal(size=source.shape)) @ rotation.T
    _assert_same(*_both(source, target, RPMConfig()), source)


def test_ropes_of_many_nodes_match_the_reference():
    # From 48 unknowns on the normal matrix is formed by BLAS outside the compiled code.
    rng = np.random.default_rng(6)
    source = random_curve(rng, 60)
    target = source @ rotation_2d(0.3).T + 0.003 * rng.normal(size=source.shape)
    _assert_same(*_both(source, target, RPMConfig(rotation_starts=1)), source)


def test_nearest_rotation_in_3d_is_the_svd_one():
    from tsmrpm._compiled import _nearest_rotation

    rng = np.random.default_rng(7)
    for matrix in [*rng.normal(size=(20, 3, 3)), np.diag([1.0, 1.0, -1.0]), np.eye(3)]:
        left, _, right = np.linalg.svd(matrix)
        left[:, 2] *= np.sign(np.linalg.det(left @ right))
        np.testing.assert_allclose(_nearest_rotation(matrix), left @ right, atol=1e-12)


_FIRST_CALL = """
import numpy as np
from numba.core import event
import tsmrpm
source = np.column_stack([np.linspace(0.0, 0.4, 21), np.zeros(21)])
with event.install_recorder("numba:compile") as recorder:
    tsmrpm.tps_rpm(source, source[::-1] + 0.01)
for _, compiled in recorder.buffer:
    function = compiled.data["dispatcher"].py_func
    print(function.__module__, function.__qualname__)
"""


def test_first_call_compiles_no_linear_algebra_or_error_messages_of_numba(tmp_path):
    # The first registration on a machine compiles its kernels (issue: 45 s before, when they
    # used numba's LAPACK bindings and array expressions with their shape-error messages).
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    listing = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True
    ).stdout.split("\n")
    compiled = {line.split()[0] for line in listing if line}
    assert "tsmrpm._compiled" in compiled
    assert not {
        name for name in compiled if name.startswith(("numba.np.linalg", "numba.cpython.unicode"))
    }
    assert "raise_with_shape_context" not in " ".join(listing)


def _stable(source, target, config):
    """Whether the reference itself keeps its match when the target moves by 1e-12."""
    reference = tps_rpm(source, target, dataclasses.replace(config, backend="numpy"))
    nudged = tps_rpm(source, target + 1e-12, dataclasses.replace(config, backend="numpy"))
    return np.abs(reference.correspondence - nudged.correspondence).max() < 1e-10


def test_plain_config_matches_the_reference_where_the_reference_is_stable():
    rng = np.random.default_rng(8)
    source = l_rope()
    compared = 0
    for _ in range(6):
        target = _grid_like_state(rng)
        if not _stable(source, target, PLAIN):
            continue
        _assert_same(*_both(source, target, PLAIN), source)
        compared += 1
    assert compared >= 3


def test_straight_source_with_a_free_affine_part_takes_the_same_minimum_norm_fit():
    # A collinear source leaves the affine map undetermined across its line: both paths return
    # the minimiser closest to the identity.
    source = l_rope(corner_deg=180.0)
    target = l_rope(corner_deg=150.0)
    _assert_same(*_both(source, target, PLAIN), source)


def test_results_are_deterministic():
    source, target = l_rope(), _grid_like_state(np.random.default_rng(1))
    first, second = tps_rpm(source, target), tps_rpm(source, target)
    assert np.array_equal(first.correspondence, second.correspondence)
    assert np.array_equal(first.transform.weights, second.transform.weights)
    assert first.objective == second.objective


def _assert_identical(a, b):
    assert np.array_equal(a.correspondence, b.correspondence)
    for field in ("weights", "linear", "translation", "shift"):
        assert np.array_equal(getattr(a.transform, field), getattr(b.transform, field))
    assert (a.objective, a.start, a.n_iter) == (b.objective, b.start, b.n_iter)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_many_registrations_equal_one_by_one_calls(workers):
    rng = np.random.default_rng(4)
    source = l_rope()
    targets = [_grid_like_state(rng) for _ in range(5)]
    config = RPMConfig(rotation_starts=2)

    one_source = tps_rpm_many(source, targets, config, workers=workers)
    sources = [l_rope(corner_deg=80.0 + 10 * k) for k in range(5)]
    many_pairs = tps_rpm_many(sources, targets, config, fixed_pairs=[(0, 0)], workers=workers)

    for target, registration in zip(targets, one_source, strict=True):
        _assert_identical(registration, tps_rpm(source, target, config))
    for pair, registration in zip(zip(sources, targets, strict=True), many_pairs, strict=True):
        _assert_identical(registration, tps_rpm(*pair, config, fixed_pairs=[(0, 0)]))


def test_many_registrations_check_their_arguments():
    source = l_rope()
    with pytest.raises(ValueError, match="one per target"):
        tps_rpm_many([source, source], [source])
    with pytest.raises(ValueError, match="workers"):
        tps_rpm_many(source, [source], workers=0)
    assert tps_rpm_many(source, []) == []


def test_backend_is_checked():
    with pytest.raises(ValueError, match="RPMConfig.backend"):
        RPMConfig(backend="fortran")
