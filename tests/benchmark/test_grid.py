import numpy as np
import pytest
from tsmrpm_bench.grid import PAPER_GRID, TRAINING_STATE, RopeState


def test_the_paper_grid_has_7350_states_with_theta_c_fastest():
    assert len(PAPER_GRID) == 7350
    assert PAPER_GRID.state(0) == RopeState(-0.2, -0.2, -45.0, 0.10, 45.0)
    assert PAPER_GRID.state(1) == RopeState(-0.2, -0.2, -45.0, 0.10, 60.0)
    assert PAPER_GRID.state(7349) == RopeState(0.2, 0.2, 45.0, 0.30, 135.0)
    states = PAPER_GRID.states()
    assert [PAPER_GRID.state(i) for i in (17, 2000, 5555)] == [states[i] for i in (17, 2000, 5555)]


def test_state_index_out_of_range_raises():
    with pytest.raises(ValueError, match="`trial_id`"):
        PAPER_GRID.state(7350)


@pytest.mark.parametrize("state", [TRAINING_STATE, RopeState(0.1, -0.2, 30.0, 0.14, 45.0)])
def test_rope_nodes_have_twenty_2cm_segments_and_the_stated_corner(state):
    nodes = state.nodes()

    assert nodes.shape == (21, 2)
    np.testing.assert_allclose(np.linalg.norm(np.diff(nodes, axis=0), axis=1), 0.02, atol=1e-12)
    np.testing.assert_allclose(nodes[0], [state.p0_x_m, state.p0_y_m])
    corner = round(state.l0_m / 0.02)
    first = nodes[corner] - nodes[0]
    second = nodes[-1] - nodes[corner]
    interior = np.degrees(
        np.arccos(np.dot(-first, second) / np.linalg.norm(first) / np.linalg.norm(second))
    )
    assert interior == pytest.approx(state.theta_c_deg)
    assert first[0] * second[1] - first[1] * second[0] > 0  # the corner turns left
    assert np.degrees(np.arctan2(first[1], first[0])) == pytest.approx(state.theta0_deg)
