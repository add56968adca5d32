import numpy as np
import pytest

from tsmrpm import RPMConfig, fit_tps, tps_rpm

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
