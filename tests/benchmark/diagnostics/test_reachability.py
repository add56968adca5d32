import numpy as np
from tsmrpm_bench.diagnostics.reachability import measure, plan_waypoints, workspace_coverage
from tsmrpm_bench.grid import RopeState, StateGrid, straightening_demo


def test_tsm_plans_of_extreme_shapes_are_reachable_waypoint_by_waypoint():
    shapes = StateGrid((0.0,), (0.0,), (0.0,), (0.10, 0.30), (45.0, 135.0))

    rows = measure(shapes, "tsm-rpm")

    assert len(rows) == 4 * 6
    assert rows["reachable"].all()
    assert (rows["ik_error_m"] <= 1e-3).all()


def test_tps_plans_stop_at_the_first_overstretching_waypoint():
    demo = straightening_demo()
    state = RopeState(0.0, 0.0, 0.0, 0.30, 90.0)  # Fig. 1: TPS-RPM overstretches

    waypoints = plan_waypoints(state, "tps-rpm", demo)

    distances = np.linalg.norm(waypoints - state.nodes()[0], axis=1)
    assert distances[-1] > 0.4 and np.all(distances[:-1] <= 0.4)
    assert len(waypoints) < len(demo)


def test_the_band_in_front_of_the_root_is_reachable():
    points = workspace_coverage(spacing_m=0.1)

    band = points[points["y_root_m"] >= -0.1]
    assert band["reachable"].all()
    assert not points["reachable"].all()  # behind the root is out of reach
