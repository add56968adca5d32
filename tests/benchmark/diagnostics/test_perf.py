import numpy as np
from tsmrpm_bench.diagnostics.baseline_rpm import baseline_tps_rpm
from tsmrpm_bench.diagnostics.perf import format_perf, many_throughput, registration_table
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
    rows = registration_table(((2, 21, 1, 1), (3, 21, 1, 1)))
    many = many_throughput(plans=2, workers=2)

    assert [(row["dim"], row["points"]) for row in rows] == [(2, 21), (3, 21)]
    for row in rows:
        assert all(np.isfinite(value) and value > 0 for value in row.values())
    assert many["parallel_paper_sweep_s"] > 0
    text = format_perf(
        {"registration": rows, "many": many, "first_call": {}, "simulation": {}, "context": {}}
    )
    assert "baseline" in text and "parallel_plans_per_s" in text
