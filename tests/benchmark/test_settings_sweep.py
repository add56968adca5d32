"""Sweeps over settings: lists of observation or registration values crossed with the grid."""

import dataclasses
import shutil
from pathlib import Path

import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import BenchConfig, ConfigError, load_config, parse_config
from tsmrpm_bench.records import TIMING_COLUMNS, NodeObservation
from tsmrpm_bench.trial import observe

from tests.benchmark.test_sweep import read_csv
from tsmrpm import RPMConfig

NOISE = {"noise_std_m": [0.0, 0.005], "drop_fraction": [0.0, 0.2]}


def test_lists_of_settings_cross_the_grid_setting_by_setting():
    config = parse_config({"observation": NOISE, "run": {"trials": [3, 11]}})
    size = len(config.grid)

    assert config.sweep == (
        ("observation.noise_std_m", (0.0, 0.005)),
        ("observation.drop_fraction", (0.0, 0.2)),
    )
    assert config.trial_count() == 4 * size
    assert config.trial_ids() == [s * size + t for s in range(4) for t in (3, 11)]
    trial = config.trial(2 * size + 11)  # noise 5 mm, nothing dropped
    assert trial.observation == NodeObservation(noise_std_m=0.005, drop_fraction=0.0)
    assert trial.setting == "noise_std_m=0.005; drop_fraction=0.0"
    assert trial.state_index == 11 and trial.state == config.grid.state(11)
    assert config.observation == NodeObservation(0.0, 0.0)  # the first values


def test_a_registration_setting_sweeps_too_and_each_value_is_checked():
    config = parse_config({"registration": {"lam0": [1.0, 0.5], "rotation_starts": 3}})
    trial = config.trial(len(config.grid))
    assert {method.rpm for method in trial.methods} == {RPMConfig(lam0=0.5, rotation_starts=3)}
    assert config.registration == RPMConfig(lam0=1.0, rotation_starts=3)
    assert trial.measure == config.registration  # the scores measure with the first values

    with pytest.raises(ConfigError, match=r"RPMConfig.rate"):
        parse_config({"registration": {"rate": [0.9, 1.5]}})
    with pytest.raises(ConfigError, match=r"observation.noise_std_m must be <= 0.1"):
        parse_config({"observation": {"noise_std_m": [0.0, 0.5]}})
    for twice in ([0.0, 0.0], [0, 0.0, 0.002], [0.0, -0.0]):  # one value, written twice
        with pytest.raises(ConfigError, match=r"lists a value twice"):
            parse_config({"observation": {"noise_std_m": twice}})
    with pytest.raises(ConfigError, match=r"RPMConfig.T_min must be smaller than T0"):
        parse_config({"registration": {"T_min": 1e-3, "T0": [0.05, 5e-4]}})
    with pytest.raises(
        ConfigError, match=r"the swept setting registration.T0=0.001; registration.T_min=0.002"
    ):
        parse_config({"registration": {"T0": [0.05, 1e-3], "T_min": [1e-5, 2e-3]}})
    # Each value beside the section's other settings: T0 = 5e-6 is fine over T_min = 1e-6.
    assert len(parse_config({"registration": {"T_min": 1e-6, "T0": [5e-6, 0.05]}}).settings) == 2


def test_a_single_value_list_is_no_sweep_and_configs_without_one_keep_their_dict():
    assert parse_config({"observation": {"noise_std_m": [0.002]}}) == BenchConfig(
        observation=NodeObservation(noise_std_m=0.002)
    )
    assert "sweep" not in BenchConfig().to_dict()
    swept = parse_config({"observation": NOISE})
    assert BenchConfig.from_dict(swept.to_dict()) == swept


def test_every_setting_of_a_state_sees_the_same_draws_scaled():
    config = parse_config({"observation": {"noise_std_m": [0.002, 0.004]}})
    low, high = config.trial(5), config.trial(len(config.grid) + 5)
    assert low.state == high.state and low.state_index == high.state_index == 5
    exact = low.state.nodes()

    a, b = (observe(trial, exact, 0).observation.points for trial in (low, high))

    assert a[1:] - exact[1:] == pytest.approx((b[1:] - exact[1:]) / 2, abs=1e-15)


def test_a_swept_run_carries_its_values_resumes_and_reports_by_setting(smoke_run, tmp_path, capsys):
    path = tmp_path / "swept.toml"
    path.write_text(
        "[run]\ntrials = [11, 2121]\n[observation]\nnoise_std_m = [0.0, 0.005]\n"
        "drop_fraction = [0.0, 0.2]\n"
    )
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")
    ids = load_config(path).trial_ids()
    first = ",".join(map(str, ids[:3]))

    assert main(["run", "--config", str(path), "--out", str(out), "--trials", first]) == 0
    assert main(["run", "--config", str(path), "--out", str(out), "--resume"]) == 0
    assert "3 of 8 trials already done" in capsys.readouterr().out
    rows = read_csv(out / "trials.csv")[1]
    assert [int(row["trial_id"]) for row in rows[::2]] == ids
    assert {row["setting"] for row in rows} == {
        f"noise_std_m={noise}; drop_fraction={drop}"
        for noise in (0.0, 0.005)
        for drop in (0.0, 0.2)
    }
    for row in rows:
        assert (
            f"noise_std_m={row['noise_std_m']}; drop_fraction={row['drop_fraction']}"
            == (row["setting"])
        )
    # Unswept, the first setting's rows are the smoke run's, up to the new columns.
    smoke = {(r["trial_id"], r["method"]): r for r in read_csv(smoke_run[0] / "trials.csv")[1]}
    for row in rows[:4]:
        theirs = smoke[row["trial_id"], row["method"]]
        for column in theirs.keys() - {"config_id", "setting", *TIMING_COLUMNS}:
            assert row[column] == theirs[column], column

    assert main(["report", str(out)]) == 0
    table = (out / "table1.md").read_text()
    assert "| method | setting |" in table
    assert table.count("noise_std_m=0.005; drop_fraction=0.2") == 2  # per method
    assert (out / "figures" / "by_observation.png").exists()


def test_resuming_with_other_swept_values_is_refused(smoke_run, tmp_path, capsys):
    path = tmp_path / "swept.toml"
    path.write_text("[run]\ntrials = [11]\n[observation]\nnoise_std_m = [0.0, 0.005]\n")
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")
    assert main(["run", "--config", str(path), "--out", str(out)]) == 0
    (out / "run.json").unlink()
    path.write_text("[run]\ntrials = [11]\n[observation]\nnoise_std_m = [0.0, 0.002]\n")

    assert main(["run", "--config", str(path), "--out", str(out), "--resume"]) == 2
    assert "is a row of another run" in capsys.readouterr().err


def test_the_noise_study_config_crosses_199_states_with_eight_settings():
    config = load_config(Path(__file__).parents[2] / "configs" / "noise.toml")
    assert len(config.trials) == 199 and len(config.settings) == 8
    assert config.methods == ("tps-rpm", "tsm-rpm", "tsm-rpm-paper", "cpd", "tsm-cpd")
    for axis in dataclasses.fields(config.grid):  # every value of every axis is visited
        values = {getattr(config.grid.state(t), axis.name) for t in config.trials}
        assert values == set(getattr(config.grid, axis.name)), axis.name


def test_a_list_valued_setting_takes_a_bare_list_as_its_value():
    # Version 0.2's exhaustive starts: no pruning stage at all.
    exhaustive = parse_config({"registration": {"start_pruning": []}})
    one_stage = parse_config({"registration": {"start_pruning": [[0.04, 0.05]]}})

    assert exhaustive.registration == RPMConfig(start_pruning=())
    assert one_stage.registration == RPMConfig(start_pruning=((0.04, 0.05),))
    assert exhaustive.sweep == one_stage.sweep == ()
    assert {m.rpm for m in exhaustive.trial(0).methods} == {RPMConfig(start_pruning=())}


def test_the_explicit_sweep_form_sweeps_a_list_valued_setting():
    config = parse_config({"registration": {"start_pruning": {"sweep": [[], [[0.04, 0.05]]]}}})

    assert config.sweep == (("registration.start_pruning", ((), ((0.04, 0.05),))),)
    assert config.registration == RPMConfig(start_pruning=())  # the first value
    second = config.trial(len(config.grid))
    assert {m.rpm.start_pruning for m in second.methods} == {((0.04, 0.05),)}
    again = BenchConfig.from_dict(config.to_dict())  # run.json's JSON turns tuples to lists
    assert again.fingerprint() == config.fingerprint()
    assert again.trial(len(config.grid)).setting == second.setting


def test_the_explicit_sweep_form_is_the_bare_list_s_sweep_with_the_same_config_id():
    bare = parse_config({"registration": {"lam0": [1.0, 0.5]}})
    explicit = parse_config({"registration": {"lam0": {"sweep": [1.0, 0.5]}}})

    assert explicit.sweep == bare.sweep
    assert explicit.fingerprint() == bare.fingerprint()


def test_a_sweep_that_is_no_list_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"registration.lam0's sweep must be a list"):
        parse_config({"registration": {"lam0": {"sweep": 1.0}}})
    with pytest.raises(ConfigError, match=r"registration.start_pruning must be a list"):
        parse_config({"registration": {"start_pruning": 0.04}})
