import numpy as np
from tsmrpm_bench.diagnostics.baseline_rpm import baseline_tps_rpm
from tsmrpm_bench.diagnostics.perf import (
    Case,
    cloud_cost,
    env_steps_per_second,
    format_perf,
    many_throughput,
    registration_table,
)
from tsmrpm_bench.grid import TRAINING_STATE


def test_baseline_registers_a_rope_onto_a_moved_copy():
    source = TRAINING_STATE.nodes()
    angle = 0.3
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    target = source @ rotation.T + [0.02, 0.01]

    warped, match = baseline_tps_rpm(source, target)

    np.testing.assert_array_equal(match.argmax(axis=1), np.arange(len(source)))
    np.testing.assert_allclose(warped, target, atol=5e-3)


def test_registration_table_and_throughput_report_every_figure():
    rows = registration_table((Case(2, 21, 1, 1), Case(2, 21, 1, 1, cloud=60), Case(3, 21, 1, 1)))
    many = many_throughput(plans=2, workers=2)

    assert [row["case"] for row in rows] == [
        "2D 21 onto 21",
        "2D 21 onto 60-point cloud",
        "3D 21 onto 21",
    ]
    for row in rows:
        numbers = [value for value in row.values() if not isinstance(value, str)]
        assert all(np.isfinite(value) and value >= 0 for value in numbers)
        assert row["default_ms"] > 0 and row["exhaustive_over_default"] > 0
    clouds = cloud_cost(rows)
    assert list(clouds) == ["2D 21 onto 60-point cloud over 21 onto 21"]
    assert clouds["2D 21 onto 60-point cloud over 21 onto 21"] > 0
    assert many["parallel_paper_sweep_s"] > 0
    text = format_perf(
        {
            "registration": rows,
            "clouds": clouds,
            "many": many,
            "first_call": {},
            "simulation": {},
            "context": {},
        }
    )
    assert "baseline" in text and "parallel_plans_per_s" in text and "60-point cloud" in text


def test_the_environments_speed_under_a_random_policy():
    figures = env_steps_per_second(steps=6)

    assert figures["steps"] == 6 and figures["steps_per_s"] > 0
    assert figures["episodes"] >= 1 and figures["sim_steps_per_episode"] > 0
    ended = sum(value for name, value in figures.items() if name.startswith("episodes_"))
    assert ended == figures["episodes"]
    assert "gym.steps_per_s" in format_perf({"registration": [], "gym": figures})


def test_the_camera_s_cost_against_a_paper_state():
    from tsmrpm_bench.diagnostics.perf import camera_cost

    figures = camera_cost(states=1)

    assert figures["render_and_cloud_ms"] > 0 and figures["trace_ms"] > 0
    assert figures["paper_state_ms"] > 0 and figures["share_of_a_paper_state"] > 0
    assert "camera.share_of_a_paper_state" in format_perf({"registration": [], "camera": figures})
