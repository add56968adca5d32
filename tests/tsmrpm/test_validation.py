import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tsmrpm
from tests.tsmrpm.ropes import l_rope, straightening_demo
from tsmrpm import (
    TPS,
    RPMConfig,
    fit_tps,
    knot_type,
    orthogonalize,
    polyline_distance,
    resample_curve,
    shape_distortion,
    shape_rms_distance,
    stretch_check,
    tps_rpm,
    tps_rpm_many,
    tps_transfer,
    trace_rope,
    tsm_transfer,
    unit_tangents,
)
from tsmrpm._validation import first_non_finite
from tsmrpm.cpd import cpd
from tsmrpm.cpd_transfer import cpd_transfer

GOOD = np.random.default_rng(0).uniform(size=(6, 2))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: fit_tps(np.zeros((5, 4)), np.zeros((5, 4))),
            r"`source` to have shape \(N, 2\) or \(N, 3\), got \(5, 4\)",
        ),
        (lambda: fit_tps(np.zeros(5), np.zeros(5)), "`source` to have shape"),
        (
            lambda: fit_tps(GOOD, np.zeros((6, 3))),
            r"`targets` to have shape \(N, 2\), got \(6, 3\)",
        ),
        (lambda: fit_tps(GOOD, np.zeros((5, 2))), r"`targets` to have shape \(6, 2\)"),
        (lambda: fit_tps(np.r_[GOOD[:5], [[np.nan, 0]]], GOOD), "`source` to contain only finite"),
        (lambda: fit_tps(GOOD, np.r_[GOOD[:5], [[np.inf, 0]]]), "`targets` to contain only finite"),
        (lambda: fit_tps(GOOD, GOOD, regularization=-1.0), "`regularization`"),
        (lambda: fit_tps(GOOD, GOOD, affine_regularization=np.nan), "`affine_regularization`"),
        (lambda: fit_tps(GOOD, GOOD, weights=np.ones(5)), r"`weights` to have shape \(6\)"),
        (lambda: fit_tps(GOOD, GOOD, weights=-np.ones(6)), "`weights` to be non-negative"),
        (lambda: fit_tps(np.zeros((0, 2)), np.zeros((0, 2))), "`source` to have at least 1"),
        (lambda: tps_rpm(GOOD[:2], GOOD), "`source` to have at least 3 points for a 2D TPS"),
        (lambda: tps_rpm(GOOD, np.zeros((6, 3))), r"`target` to have shape \(N, 2\), got \(6, 3\)"),
        (lambda: tps_rpm(GOOD, np.zeros((0, 2))), "`target` to have at least 1"),
        (lambda: tps_rpm(GOOD * np.nan, GOOD), "`source` to contain only finite"),
        (lambda: tps_rpm(GOOD, GOOD, fixed_pairs=[(0, 9)]), "`fixed_pairs` rows"),
        (lambda: tps_rpm(GOOD, GOOD, fixed_pairs=[(0, 0), (0, 1)]), "`fixed_pairs` to use each"),
        (lambda: tps_rpm(GOOD, GOOD, fixed_pairs=[(0.5, 1)]), "`fixed_pairs` to be integer pairs"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"rate": 1.0}, "rate"),
        ({"rate": 0.0}, "rate"),
        ({"T0": -1.0}, "T0"),
        ({"T_min": 0.1}, "T_min"),
        ({"T_min": 0.0}, "T_min"),
        ({"lam0": -1.0}, "lam0"),
        ({"lam_min": -1e-3}, "lam_min"),
        ({"outlier_distance": 0.0}, "outlier_distance"),
        ({"inner_iterations": 0}, "inner_iterations"),
        ({"sinkhorn_iterations": 2.5}, "sinkhorn_iterations"),
        ({"sinkhorn_tol": np.inf}, "sinkhorn_tol"),
        ({"affine_regularization": -1.0}, "affine_regularization"),
        ({"rotation_starts": 0}, "rotation_starts"),
        ({"normalize": "yes"}, "normalize"),
        ({"normalized_radius": 0.0}, "normalized_radius"),
    ],
)
def test_invalid_config_raises_value_error_naming_the_field(settings, field):
    with pytest.raises(ValueError, match=rf"RPMConfig\.{field}"):
        RPMConfig(**settings)


def test_config_is_frozen_with_the_papers_schedule():
    config = RPMConfig()
    assert (config.T0, config.lam0, config.rate, config.T_min) == (0.05, 1.0, 0.93, 1e-5)
    assert config.n_steps == 118
    with pytest.raises(AttributeError):
        config.T0 = 1.0


# The rule of tsmrpm._validation, function by function: an argument the library cannot compute
# with finitely raises, naming it. Each row: (function, arguments replacing its valid ones,
# expected exception, fragment of the message).

ROPE = l_rope()
BENT = l_rope(first_side=0.15, corner_deg=120.0, heading_deg=20.0)
DEMO = straightening_demo()
FRAMES_2D = np.stack([np.eye(2)] * len(ROPE))
SPLINE = fit_tps(ROPE, BENT, regularization=1e-3)
ROPE_3D = np.column_stack([ROPE, ROPE[:, 0] * ROPE[:, 1]])
HUGE = 1e151  # beyond MAX_MAGNITUDE = 1e150
NORMALIZED = RPMConfig(normalize=True)
UNIT_WARNING = pytest.mark.filterwarnings("ignore:The clouds span")


def evaluate(points):
    return SPLINE(points)


def jacobian(points):
    return SPLINE.jacobian(points)


def identity(dim):
    return TPS.identity(dim)


VALID = {
    fit_tps: {"source": ROPE, "targets": BENT},
    evaluate: {"points": BENT},
    jacobian: {"points": BENT},
    identity: {"dim": 2},
    tps_rpm: {"source": ROPE, "target": BENT},
    tps_rpm_many: {"sources": ROPE, "targets": [BENT, BENT]},
    tps_transfer: {
        "train_points": ROPE,
        "test_points": BENT,
        "positions": ROPE,
        "rotations": FRAMES_2D,
    },
    tsm_transfer: {"train_frames": DEMO, "test_points": BENT, "grasp_index": 20},
    resample_curve: {"points": BENT, "count": 11},
    unit_tangents: {"curves": BENT},
    shape_distortion: {"a": ROPE, "b": BENT},
    shape_rms_distance: {"a": ROPE, "b": BENT},
    stretch_check: {"root_positions": ROPE[0], "grasp_positions": BENT, "length": 0.4},
    orthogonalize: {"matrices": np.stack([np.eye(3)] * 4)},
    RPMConfig: {},
    cpd: {"source": ROPE, "target": BENT},
    cpd_transfer: {"train_points": ROPE, "test_points": BENT, "positions": ROPE},
    trace_rope: {"cloud": BENT, "root": BENT[0], "length": 0.4},
    polyline_distance: {"a": ROPE, "b": BENT},
    knot_type: {"points": ROPE_3D},
}

REAL = "to be a real numeric array, got"
MAGNITUDE = r"to have entries of magnitude at most 1e\+150"
CONFIG = r"Expected `config` to be an instance of RPMConfig, got dict; use RPMConfig\(\*\*values\)"


def row(function, arguments, error, message, marks=()):
    label = f"{function.__name__}-{'-'.join(arguments) or 'defaults'}"
    return pytest.param(function, arguments, error, message, id=label, marks=marks)


CPD_CONFIG = r"Expected `config` to be an instance of CPDConfig, got dict; use CPDConfig"

REJECTED = [
    row(trace_rope, {"cloud": BENT[:0]}, ValueError, "`cloud` to have at least 1 points, got 0"),
    row(trace_rope, {"cloud": BENT + np.nan}, ValueError, "`cloud` to contain only finite"),
    row(trace_rope, {"root": np.zeros(3)}, ValueError, r"`root` to have shape \(2\)"),
    row(trace_rope, {"length": -1.0}, ValueError, "`length` to be a finite number > 0"),
    row(trace_rope, {"nodes": 1}, ValueError, r"`nodes` to be an integer in \[2, 10000\]"),
    row(trace_rope, {"root": BENT[0] + 5.0}, ValueError, "`root` within `max_gap`"),
    row(polyline_distance, {"a": ROPE[:1]}, ValueError, "`a` to have at least 2 points, got 1"),
    row(polyline_distance, {"b": np.zeros((3, 3))}, ValueError, r"`b` to have shape \(N, 2\)"),
    row(knot_type, {"points": ROPE}, ValueError, r"`points` to have shape \(N, 3\), got \(21, 2\)"),
    row(
        knot_type, {"points": ROPE_3D[:3]}, ValueError, "`points` to have at least 4 points, got 3"
    ),
    row(knot_type, {"points": ROPE_3D + np.nan}, ValueError, "`points` to contain only finite"),
    row(knot_type, {"closed": "yes"}, ValueError, "`closed` to be True or False, got 'yes'"),
    # cpd and cpd_transfer: the same rules as TPS-RPM's.
    row(cpd, {"source": ROPE + 0j}, ValueError, f"`source` {REAL} complex128"),
    row(cpd, {"target": BENT * HUGE}, ValueError, f"`target` {MAGNITUDE}"),
    row(cpd, {"target": np.full_like(BENT, np.nan)}, ValueError, "`target` to contain only"),
    row(cpd, {"config": {"beta": 2.0}}, TypeError, CPD_CONFIG),
    row(cpd_transfer, {"config": {"beta": 2.0}}, TypeError, CPD_CONFIG),
    row(cpd_transfer, {"positions": ROPE.astype(str)}, ValueError, f"`positions` {REAL} strings"),
    row(cpd_transfer, {"registration": "x"}, TypeError, "`registration` to be an instance"),
    # fit_tps: arrays, scalars, and scales whose fit would overflow.
    row(fit_tps, {"source": ROPE + 0j}, ValueError, f"`source` {REAL} complex128"),
    row(fit_tps, {"targets": BENT.astype(str)}, ValueError, f"`targets` {REAL} strings"),
    row(fit_tps, {"source": ROPE.astype(object)}, ValueError, f"`source` {REAL} an array of"),
    row(fit_tps, {"source": [[0.0, 0.0], [1.0]]}, ValueError, f"`source` {REAL} a list"),
    row(fit_tps, {"source": None}, ValueError, f"`source` {REAL} NoneType"),
    row(fit_tps, {"weights": np.ones(21, bool)}, ValueError, f"`weights` {REAL} bool"),
    row(fit_tps, {"source": ROPE * 1e200}, ValueError, f"`source` {MAGNITUDE}, got 2e"),
    row(fit_tps, {"targets": BENT + HUGE}, ValueError, f"`targets` {MAGNITUDE}"),
    row(fit_tps, {"weights": np.full(21, np.inf)}, ValueError, "`weights` to contain only finite"),
    row(
        fit_tps,
        {"regularization": "a"},
        ValueError,
        "Expected `regularization` to be a finite number >= 0, got 'a'.",
    ),
    row(fit_tps, {"regularization": True}, ValueError, "`regularization` to be a finite number"),
    row(fit_tps, {"regularization": None}, ValueError, "`regularization` to be a finite number"),
    row(fit_tps, {"regularization": np.inf}, ValueError, "`regularization` to be a finite number"),
    row(
        fit_tps,
        {"regularization": 1e300},
        ValueError,
        "`regularization` at most 1e\\+300 in units of `source`'s RMS radius",
    ),
    row(fit_tps, {"affine_regularization": [1.0]}, ValueError, "`affine_regularization`"),
    row(
        fit_tps,
        {"source": ROPE * 1e-160, "targets": BENT * 1e-160},
        ValueError,
        "`source` to have an RMS radius of 0 or at least 1e-150",
    ),
    row(
        fit_tps,
        {"source": ROPE * 1e-100, "targets": BENT * 1e-100, "regularization": 1e150},
        ValueError,
        "`regularization` at most 1e\\+300 in units of `source`'s RMS radius",
    ),
    # A fitted spline, evaluated far beyond its centres.
    row(evaluate, {"points": BENT + 1j}, ValueError, f"`points` {REAL} complex128"),
    row(evaluate, {"points": BENT + 1e150}, ValueError, "`points` within 1e\\+150 source radii"),
    row(evaluate, {"points": BENT + HUGE}, ValueError, f"`points` {MAGNITUDE}"),
    row(jacobian, {"points": BENT + 1e150}, ValueError, "`points` within 1e\\+150 source radii"),
    row(jacobian, {"points": BENT[:, :1]}, ValueError, r"`points` to have shape \(N, 2\)"),
    row(identity, {"dim": 4}, ValueError, r"`dim` in \(2, 3\)"),
    row(identity, {"dim": 2.0}, ValueError, r"`dim` in \(2, 3\)"),
    # tps_rpm: the config's type, the clouds, and scales that would overflow.
    row(tps_rpm, {"config": {"T0": 0.05}}, TypeError, CONFIG),
    row(tps_rpm, {"config": None}, TypeError, "`config` to be an instance of RPMConfig, got None"),
    row(tps_rpm, {"target": BENT + 1j}, ValueError, f"`target` {REAL} complex128"),
    row(tps_rpm, {"source": ROPE * 1e200}, ValueError, f"`source` {MAGNITUDE}"),
    row(tps_rpm, {"fixed_pairs": [(0j, 0)]}, ValueError, r"`fixed_pairs` .* \(1, 2\) of complex"),
    row(tps_rpm, {"fixed_pairs": [(0, 0), (1,)]}, ValueError, "`fixed_pairs` .* ragged"),
    row(
        tps_rpm,
        {"source": ROPE * 1e-100, "target": BENT * 1e100, "config": NORMALIZED},
        ValueError,
        "`target` within 1e\\+150 of the source's centroid in the schedule's units",
    ),
    row(
        tps_rpm,
        {"source": ROPE * 1e-160, "target": BENT, "config": NORMALIZED},
        ValueError,
        "`source` to have an RMS radius .* within a factor 1e\\+150 of RPMConfig.normalized_radius",
    ),
    row(
        tps_rpm,
        {"source": ROPE * 1e-100, "target": BENT * 1e-100, "config": RPMConfig(lam0=1e150)},
        ValueError,
        r"RPMConfig.lam0 \(or lam_min\) at most 1e\+300 in units of `source`'s RMS radius",
        marks=UNIT_WARNING,
    ),
    row(
        tps_rpm,
        {
            "source": ROPE * 1e100,
            "target": BENT * 1e100,
            "config": RPMConfig(normalize=True, lam0=1e150),
        },
        ValueError,
        "`source`, `target` and `config` .* registration's regularization is not finite",
    ),
    # tps_rpm_many names the cloud by its index.
    row(tps_rpm_many, {"config": {"T0": 0.05}}, TypeError, CONFIG),
    row(tps_rpm_many, {"targets": 5}, ValueError, "`targets` to be a sequence of point clouds"),
    row(tps_rpm_many, {"targets": [BENT, BENT + 0j]}, ValueError, rf"`targets\[1\]` {REAL}"),
    row(
        tps_rpm_many, {"sources": [ROPE * 1e200, ROPE]}, ValueError, rf"`sources\[0\]` {MAGNITUDE}"
    ),
    # tps_transfer.
    row(tps_transfer, {"config": {"T0": 0.05}}, TypeError, CONFIG),
    row(tps_transfer, {"positions": ROPE + 0j}, ValueError, f"`positions` {REAL} complex128"),
    row(tps_transfer, {"positions": ROPE + 1e150}, ValueError, "`positions` within 1e\\+150"),
    row(tps_transfer, {"rotations": FRAMES_2D * 1e200}, ValueError, f"`rotations` {MAGNITUDE}"),
    row(
        tps_transfer,
        {"orthogonalization": "cross", "approach_axis": "z"},
        ValueError,
        r"`approach_axis` in \[0, 2\)",
    ),
    row(tps_transfer, {"orthogonalization": 1}, ValueError, "`orthogonalization`"),
    # tsm_transfer.
    row(tsm_transfer, {"config": {"T0": 0.05}}, TypeError, CONFIG),
    row(tsm_transfer, {"registration": {}}, TypeError, "`registration` to be an instance of"),
    row(tsm_transfer, {"train_frames": DEMO + 0j}, ValueError, f"`train_frames` {REAL} complex"),
    row(tsm_transfer, {"test_points": BENT * 1e200}, ValueError, f"`test_points` {MAGNITUDE}"),
    row(tsm_transfer, {"rope_length": "a"}, ValueError, "`rope_length` to be a finite number > 0"),
    row(tsm_transfer, {"rope_length": 1e200}, ValueError, "`rope_length` .* at most 1e\\+150"),
    row(
        tsm_transfer,
        {"rope_length": 0.4, "rope_nodes": 10**6},
        ValueError,
        "`rope_nodes` to be an integer >= 2 for variant='cartesian' and at most 10000",
    ),
    row(tsm_transfer, {"variant": ["cartesian"]}, ValueError, "`variant`"),
    row(tsm_transfer, {"grasp_index": "3"}, ValueError, "`grasp_index` to be an integer"),
    # The curve helpers.
    row(resample_curve, {"count": 10**9}, ValueError, r"`count` to be an integer in \[2, 10000\]"),
    row(resample_curve, {"count": 5.0}, ValueError, "`count` to be an integer"),
    row(resample_curve, {"count": True}, ValueError, "`count` to be an integer"),
    row(resample_curve, {"points": BENT + 1j}, ValueError, f"`points` {REAL} complex128"),
    row(resample_curve, {"points": BENT[:1]}, ValueError, "`points` to have at least 2 points"),
    row(unit_tangents, {"curves": "abc"}, ValueError, f"`curves` {REAL} strings"),
    row(unit_tangents, {"curves": BENT * 1e200}, ValueError, f"`curves` {MAGNITUDE}"),
    row(unit_tangents, {"curves": BENT[:, 0]}, ValueError, r"`curves` to have shape \(\.\.\., N"),
    row(unit_tangents, {"curves": DEMO + 1j, "name": "frames"}, ValueError, f"`frames` {REAL}"),
    # Shapes and the stretch check.
    row(shape_distortion, {"config": {"T0": 0.05}}, TypeError, CONFIG),
    row(shape_distortion, {"a": ROPE + 0j}, ValueError, f"`a` {REAL} complex128"),
    row(shape_distortion, {"b": BENT * 1e200}, ValueError, f"`b` {MAGNITUDE}"),
    row(shape_rms_distance, {"a": ROPE + 0j}, ValueError, f"`a` {REAL} complex128"),
    row(shape_rms_distance, {"b": BENT.astype(str)}, ValueError, f"`b` {REAL} strings"),
    row(stretch_check, {"length": "a"}, ValueError, "`length` to be a finite number > 0, got 'a'"),
    row(stretch_check, {"length": 1e200}, ValueError, "`length` .* at most 1e\\+150"),
    row(stretch_check, {"root_positions": ROPE[0] + 0j}, ValueError, f"`root_positions` {REAL}"),
    row(
        stretch_check,
        {"grasp_positions": BENT * 1e200},
        ValueError,
        f"`grasp_positions` {MAGNITUDE}",
    ),
    # orthogonalize.
    row(orthogonalize, {"matrices": np.eye(3) + 0j}, ValueError, f"`matrices` {REAL} complex128"),
    row(orthogonalize, {"matrices": np.eye(3) * 1e200}, ValueError, f"`matrices` {MAGNITUDE}"),
    row(orthogonalize, {"matrices": np.eye(4)}, ValueError, "`matrices` .* n = 2 or 3"),
    row(
        orthogonalize, {"matrices": np.zeros((3, 2))}, ValueError, r"`matrices` .* \(\.\.\., n, n\)"
    ),
    row(orthogonalize, {"method": 1}, ValueError, "`orthogonalization`"),
    row(orthogonalize, {"method": "cross", "approach_axis": 1.5}, ValueError, "`approach_axis`"),
    # RPMConfig: every field against its bound.
    row(RPMConfig, {"lam0": 1e308}, ValueError, r"RPMConfig.lam0 .* in \[0, 1e\+150\]"),
    row(
        RPMConfig, {"T0": 1e308, "T_min": 1e-308}, ValueError, r"RPMConfig.T0 .* \[1e-150, 1e\+150"
    ),
    row(RPMConfig, {"T_min": 1e-308}, ValueError, r"RPMConfig.T_min .* \[1e-150, 1e\+150\]"),
    row(RPMConfig, {"outlier_distance": 1e-200}, ValueError, "RPMConfig.outlier_distance"),
    row(RPMConfig, {"normalized_radius": 1e200}, ValueError, "RPMConfig.normalized_radius"),
    row(
        RPMConfig,
        {"rate": 1 - 1e-9},
        ValueError,
        "RPMConfig.rate, T0 and T_min give 8517193429 annealing steps, more than the 10000",
    ),
    row(RPMConfig, {"rate": "0.9"}, ValueError, r"RPMConfig.rate must lie in \(0, 1\)"),
    row(RPMConfig, {"T0": "a"}, ValueError, "RPMConfig.T0 must be a finite number"),
    row(RPMConfig, {"T0": 0.05 + 0j}, ValueError, "RPMConfig.T0 must be a finite number"),
    row(RPMConfig, {"lam0": True}, ValueError, "RPMConfig.lam0 must be a finite number"),
    row(RPMConfig, {"rotation_starts": 10**6}, ValueError, r"rotation_starts .* in \[1, 360\]"),
    row(RPMConfig, {"inner_iterations": 101}, ValueError, r"inner_iterations .* in \[1, 100\]"),
    row(RPMConfig, {"sinkhorn_iterations": 10**5}, ValueError, r"sinkhorn_iterations .* 10000\]"),
    row(
        RPMConfig,
        {"lam0": 1e100, "affine_regularization": 1e100},
        ValueError,
        "RPMConfig.affine_regularization times the largest lambda .* at most 1e\\+150",
    ),
    row(RPMConfig, {"backend": ["numpy"]}, ValueError, "RPMConfig.backend"),
]


@pytest.mark.parametrize(("function", "arguments", "error", "message"), REJECTED)
def test_an_argument_that_cannot_be_computed_with_is_refused_by_name(
    function, arguments, error, message
):
    with pytest.raises(error, match=message):
        function(**{**VALID[function], **arguments})


def test_every_public_function_is_in_the_table():
    public = {getattr(tsmrpm, name) for name in tsmrpm.__all__}
    callables = {item for item in public if callable(item) and not isinstance(item, type)}
    covered = {function for function, *_ in (param.values for param in REJECTED)}
    assert callables - covered == set()
    assert {fit_tps, evaluate, jacobian, identity, RPMConfig} <= covered


@pytest.mark.parametrize("function", list(VALID))
def test_the_valid_arguments_of_the_table_are_accepted(function):
    function(**VALID[function])


def test_the_bounds_of_the_config_are_inclusive():
    at_bounds = RPMConfig(
        T0=1e150,
        T_min=1e-150,
        lam0=1e150,
        outlier_distance=1e150,
        sinkhorn_tol=1e-150,
        normalized_radius=1e-150,
        inner_iterations=100,
        sinkhorn_iterations=10_000,
        rotation_starts=360,
    )
    assert at_bounds.n_steps <= 10_000
    assert RPMConfig(T0=1.0, T_min=0.99**9999.5, rate=0.99).n_steps == 10_000
    with pytest.raises(ValueError, match="10001 annealing steps"):
        RPMConfig(T0=1.0, T_min=0.99**10000.5, rate=0.99)


@pytest.mark.parametrize("scale", [1e-140, 1e-6, 1e6, 1e140])
def test_normalized_registration_is_the_same_at_any_legal_scale(scale):
    """The bounds leave the normalised schedule's invariance to units intact, up to 1e140."""
    config = RPMConfig(normalize=True, rotation_starts=2)
    shift = 3.0 * scale

    metres = tps_rpm(ROPE, BENT, config)
    scaled = tps_rpm(scale * ROPE + shift, scale * BENT + shift, config)

    np.testing.assert_allclose(scaled.correspondence, metres.correspondence, atol=1e-6)
    np.testing.assert_allclose(
        (scaled.transform(scale * ROPE + shift) - shift) / scale, metres.transform(ROPE), atol=1e-8
    )
    assert scaled.objective == pytest.approx(metres.objective * scale**2, rel=1e-5)
    assert scaled.temperature == pytest.approx(metres.temperature * scale**2, rel=1e-9)


@pytest.mark.parametrize("scale", [1e-140, 1e-6, 1e6, 1e140])
def test_fits_and_transfers_are_the_same_at_any_legal_scale(scale):
    spline = fit_tps(scale * ROPE, scale * BENT, regularization=1e-3 * scale**2)
    np.testing.assert_allclose(spline(scale * BENT) / scale, SPLINE(BENT), atol=1e-9)
    np.testing.assert_allclose(spline.jacobian(scale * BENT), SPLINE.jacobian(BENT), atol=1e-8)

    config = RPMConfig(normalize=True)
    plan = tsm_transfer(scale * DEMO, scale * BENT, 20, config=config, rope_length=0.4 * scale)
    reference = tsm_transfer(DEMO, BENT, 20, config=config, rope_length=0.4)
    assert plan.grasp_index == reference.grasp_index
    np.testing.assert_allclose(plan.shapes / scale, reference.shapes, atol=1e-9)
    poses = tps_transfer(ROPE * scale, BENT * scale, ROPE * scale, FRAMES_2D, config=config)
    np.testing.assert_allclose(
        poses.rotations,
        tps_transfer(ROPE, BENT, ROPE, FRAMES_2D, config=config).rotations,
        atol=1e-8,
    )


def _names_an_argument(error: Exception) -> bool:
    return type(error) in (ValueError, TypeError) and (
        "`" in str(error) or "RPMConfig." in str(error)
    )


@settings(max_examples=40, deadline=None)
@given(
    source_exponent=st.integers(-170, 160),
    target_exponent=st.integers(-170, 160),
    dim=st.sampled_from([2, 3]),
    normalize=st.booleans(),
)
@pytest.mark.filterwarnings("ignore:The clouds span")
def test_finite_input_gives_a_finite_registration_or_an_error_naming_an_argument(
    source_exponent, target_exponent, dim, normalize
):
    source, target = ROPE * 10.0**source_exponent, BENT * 10.0**target_exponent
    if dim == 3:
        source = np.column_stack([source, source[:, 0] * ROPE[:, 0]])
        target = np.column_stack([target, -target[:, 1]])
    try:
        spline = fit_tps(source, target[: len(source)], regularization=1e-3)
        values = spline(target)
    except Exception as error:  # what is raised is the point of the test
        assert _names_an_argument(error), repr(error)
    else:
        assert np.all(np.isfinite(values))
    try:
        registration = tps_rpm(source, target, RPMConfig(normalize=normalize, rotation_starts=1))
    except Exception as error:
        assert _names_an_argument(error), repr(error)
    else:
        assert first_non_finite(registration) is None
