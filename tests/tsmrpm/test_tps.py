import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import RBFInterpolator

from tsmrpm import fit_tps
from tsmrpm.tps import TPSBasis


def spread_points(rng, count, dim):
    return rng.uniform(-1.0, 1.0, size=(count, dim))


@pytest.mark.parametrize(("dim", "scipy_kernel"), [(2, "thin_plate_spline"), (3, "linear")])
def test_interpolation_agrees_with_scipy_rbf_interpolator(dim, scipy_kernel):
    rng = np.random.default_rng(1)
    source = spread_points(rng, 25, dim)
    targets = source + 0.2 * rng.normal(size=source.shape)
    queries = spread_points(rng, 40, dim) * 1.5
    reference = RBFInterpolator(source, targets, kernel=scipy_kernel, degree=1)

    spline = fit_tps(source, targets)

    np.testing.assert_allclose(spline(source), targets, atol=1e-10)
    np.testing.assert_allclose(spline(queries), reference(queries), atol=1e-9)


@given(
    seed=st.integers(0, 2**32 - 1),
    dim=st.sampled_from([2, 3]),
    regularization=st.sampled_from([0.0, 1e-3, 1.0, 100.0]),
)
def test_affine_maps_are_reproduced_exactly_for_any_lambda(seed, dim, regularization):
    rng = np.random.default_rng(seed)
    source = spread_points(rng, 15, dim)
    linear = rng.normal(size=(dim, dim))
    offset = rng.normal(size=dim)
    queries = spread_points(rng, 10, dim) * 3

    spline = fit_tps(source, source @ linear + offset, regularization)

    np.testing.assert_allclose(spline(queries), queries @ linear + offset, atol=1e-9)
    np.testing.assert_allclose(
        spline.jacobian(queries), np.broadcast_to(linear.T, (10, dim, dim)), atol=1e-9
    )
    assert spline.bending_energy == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_jacobian_matches_finite_differences(dim):
    rng = np.random.default_rng(2)
    source = spread_points(rng, 20, dim)
    spline = fit_tps(source, source + 0.3 * np.sin(3 * source), regularization=1e-3)
    queries = spread_points(rng, 8, dim)
    step = 1e-6

    columns = [
        (spline(queries + step * axis) - spline(queries - step * axis)) / (2 * step)
        for axis in np.eye(dim)
    ]
    finite_difference = np.stack(columns, axis=2)

    np.testing.assert_allclose(spline.jacobian(queries), finite_difference, atol=1e-6)


def test_bending_energy_grows_as_lambda_shrinks():
    rng = np.random.default_rng(3)
    source = spread_points(rng, 20, 2)
    targets = source + 0.2 * np.sin(4 * source)

    energies = [fit_tps(source, targets, lam).bending_energy for lam in (10.0, 1.0, 0.1, 0.0)]

    assert energies[0] > 0
    assert np.all(np.diff(energies) > 0)


def test_straight_rope_is_collinear_yet_fits_and_keeps_the_normal_direction():
    rope = np.column_stack([np.linspace(0, 0.4, 21), np.zeros(21)])
    targets = np.column_stack([2 * rope[:, 0] + 0.1, np.sin(5 * rope[:, 0])])

    for lam in (0.0, 1e-3, 1.0):
        spline = fit_tps(rope, targets, lam)
        off_line = np.array([[0.2, 0.05], [0.3, -0.1]])
        assert np.all(np.isfinite(spline(off_line)))
        assert np.all(np.isfinite(spline.jacobian(off_line)))
        # Across the line the affine part is undetermined: it is left as the identity, so on
        # the line (where the kernels have no normal derivative) df/dy = (0, 1).
        on_line = np.array([[0.21, 0.0], [0.33, 0.0]])
        np.testing.assert_allclose(spline.jacobian(on_line)[:, :, 1], [[0, 1], [0, 1]], atol=1e-9)
    np.testing.assert_allclose(fit_tps(rope, targets)(rope), targets, atol=1e-9)


def test_affine_map_of_a_straight_rope_is_reproduced_along_the_rope():
    rope = np.column_stack([np.linspace(0, 0.4, 21), np.zeros(21)])
    rotation = np.array([[0.0, -1.0], [1.0, 0.0]])
    targets = rope @ rotation.T + [0.3, 0.2]

    spline = fit_tps(rope, targets, regularization=1.0)

    np.testing.assert_allclose(spline(rope), targets, atol=1e-9)


def test_planar_rope_given_as_3d_points_fits():
    rng = np.random.default_rng(4)
    planar = np.column_stack([rng.uniform(-0.2, 0.2, (21, 2)), np.full(21, 0.05)])
    targets = planar + [0.1, 0.0, 0.0] + 0.01 * rng.normal(size=planar.shape)

    spline = fit_tps(planar, targets, 1e-3)

    assert np.all(np.isfinite(spline(planar + [0, 0, 0.1])))
    assert np.all(np.isfinite(spline.jacobian(planar)))


def test_duplicate_points_give_finite_results_and_average_their_targets():
    rng = np.random.default_rng(5)
    source = spread_points(rng, 15, 2)
    duplicated = np.vstack([source, source[:2]])
    targets = np.vstack([source, source[:2] + 0.1])

    spline = fit_tps(duplicated, targets)

    assert np.all(np.isfinite(spline(spread_points(rng, 10, 2))))
    np.testing.assert_allclose(spline(source[:2]), source[:2] + 0.05, atol=1e-8)


@pytest.mark.parametrize("dim", [2, 3])
def test_fit_is_unchanged_by_a_1e6_shift_and_a_1e3_scale(dim):
    rng = np.random.default_rng(6)
    source = spread_points(rng, 20, dim)
    targets = source + 0.2 * np.sin(3 * source)
    queries = spread_points(rng, 10, dim)
    scale, shift = 1e3, 1e6
    lam = 1e-2
    # lambda carries units: the 2D kernel scales as length^2, the 3D one as length.
    scaled_lam = lam * scale ** (2 if dim == 2 else 1)

    spline = fit_tps(source, targets, lam)
    moved = fit_tps(scale * source + shift, scale * targets + shift, scaled_lam)

    np.testing.assert_allclose(
        (moved(scale * queries + shift) - shift) / scale, spline(queries), atol=1e-9
    )
    np.testing.assert_allclose(
        moved.jacobian(scale * queries + shift), spline.jacobian(queries), atol=1e-9
    )


def test_weights_let_a_point_be_ignored():
    rng = np.random.default_rng(7)
    source = spread_points(rng, 12, 2)
    targets = source.copy()
    targets[0] += 5.0

    spline = fit_tps(source, targets, 1e-3, weights=np.r_[0.0, np.ones(11)])

    np.testing.assert_allclose(spline(source[1:]), source[1:], atol=1e-9)


def test_affine_regularization_pulls_the_linear_part_to_the_identity():
    rng = np.random.default_rng(8)
    source = spread_points(rng, 12, 2)
    targets = 3.0 * source

    free = fit_tps(source, targets, 1.0)
    pulled = fit_tps(source, targets, 1.0, affine_regularization=100.0)

    np.testing.assert_allclose(free.linear, 3 * np.eye(2), atol=1e-9)
    assert np.linalg.norm(pulled.linear - np.eye(2)) < np.linalg.norm(free.linear - np.eye(2))


@pytest.mark.parametrize("dim", [2, 3])
def test_a_basis_evaluates_its_fits_at_the_source_like_the_spline_does(dim):
    rng = np.random.default_rng(dim)
    source = rng.normal(size=(12, dim))
    basis = TPSBasis.of(source)
    fit = basis.fit(source + 0.1 * rng.normal(size=source.shape), 0.05)

    np.testing.assert_allclose(basis.at_source(fit), fit(source), atol=1e-12)
