"""The cost diagnostics measure what they say, through the real trial and sweep paths."""

import pytest
from tsmrpm_bench import configs
from tsmrpm_bench.config import load_config
from tsmrpm_bench.diagnostics.executor_cost import NullRunner, sweep_cost
from tsmrpm_bench.diagnostics.trial_cost import compare, measure
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS
from tsmrpm_bench.tasks import TASKS, columns_of

COLUMNS = [column.name for column in columns_of(TASKS.get("straighten"))]
STATE_COLUMNS = [column.name for column in ROPE_STATE_COLUMNS]


def test_trial_cost_times_every_state_asked_for():
    figures = measure(configs.resolve("smoke"), trials=[0, 3], stride=1)

    assert set(figures["cpu_s"]) == {"0", "3"}
    assert all(seconds > 0 for seconds in figures["cpu_s"].values())


def test_trial_cost_compares_the_states_both_measured():
    old = {"cpu_s": {"1": 2.0, "2": 4.0, "3": 1.0}}
    new = {"cpu_s": {"1": 1.0, "2": 1.0, "4": 9.0}}

    text = compare(old, new)

    assert text.startswith("2 states: old 3.000 s, new 1.000 s")
    assert "median 0.375" in text and "of the totals 0.333" in text
    with pytest.raises(ValueError, match="share none"):
        compare(old, {"cpu_s": {"9": 1.0}})


def test_null_runner_rows_are_a_state_s_rows_without_results():
    config = load_config(configs.resolve("paper"))

    rows = NullRunner(config)(1234)

    assert [row.method for row in rows] == list(config.methods)
    state = config.trial(1234).state
    for row in rows:
        assert row.trial_id == 1234 and row.status == "ok"
        assert all(getattr(row, column) == getattr(state, column) for column in STATE_COLUMNS)
        assert row.distortion_m2 is None and len(row.as_dict()) == len(COLUMNS)


def test_executor_cost_runs_null_states_through_the_pool():
    wall_s, cpu_s = sweep_cost(load_config(configs.resolve("paper")), 4, "process")

    assert wall_s > 0 and cpu_s > 0
