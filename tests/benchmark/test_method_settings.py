"""A config's [methods.NAME] tables: a method's own fields, set or swept, checked by type; only
a method with an `rpm` field gets the [registration] settings."""

import pytest
from tsmrpm_bench.config import BenchConfig, ConfigError, parse_config

from tsmrpm import RPMConfig

TWO = {"run": {"methods": ["tps-rpm", "cpd"], "trials": [5]}}


def test_a_method_table_sets_the_method_s_fields():
    config = parse_config({**TWO, "methods": {"tps-rpm": {"anchored": True}}})

    tps = config.trial(5).method("tps-rpm")
    assert tps.anchored is True and tps.name == "tps-rpm"
    assert config.trial_count() == 7350  # one value: no sweep


def test_a_list_of_values_is_swept_and_named_in_the_setting():
    config = parse_config({**TWO, "methods": {"tps-rpm": {"anchored": [False, True]}}})

    assert config.sweep == (("methods.tps-rpm.anchored", (False, True)),)
    assert config.trial_count() == 2 * 7350
    first, second = config.trial(5), config.trial(7350 + 5)
    assert (first.method("tps-rpm").anchored, second.method("tps-rpm").anchored) == (False, True)
    assert (first.setting, second.setting) == ("tps-rpm.anchored=False", "tps-rpm.anchored=True")
    assert first.method("cpd") == second.method("cpd")  # the other method is untouched


def test_registration_settings_reach_only_the_rpm_methods():
    config = parse_config({**TWO, "registration": {"lam0": [0.5, 1.0]}})

    trial = config.trial(5)
    assert trial.method("tps-rpm").rpm.lam0 == 0.5
    assert not hasattr(trial.method("cpd"), "rpm")
    assert trial.measure == config.registration == RPMConfig(lam0=0.5)


def test_configs_without_method_tables_keep_their_dict():
    assert "method_settings" not in BenchConfig().to_dict()
    config = parse_config({**TWO, "methods": {"tps-rpm": {"anchored": True}}})
    assert BenchConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(
    ("methods", "message"),
    [
        (
            {"tsm-rpm": {"anchored": True}},
            r"\[methods.tsm-rpm\] sets a method the run does not use",
        ),
        ({"tps-rpm": {"speed": 1.0}}, r"unknown key 'speed' in \[methods.tps-rpm\]"),
        ({"tps-rpm": {"rpm": 1.0}}, r"unknown key 'rpm' in \[methods.tps-rpm\]"),
        ({"tps-rpm": {"anchored": 1}}, "methods.tps-rpm.anchored must be true or false, got 1"),
        ({"tps-rpm": {"anchored": [True, True]}}, "methods.tps-rpm.anchored lists a value twice"),
        (
            {"cpd": {"config": 1.0}},
            r"methods.cpd.config must be a table \(\[methods.cpd.config\]\) of w, beta",
        ),
        ({"tps-rpm": 3}, r"\[methods.tps-rpm\] must be a table"),
    ],
)
def test_a_bad_method_table_is_refused_naming_the_key(methods, message):
    with pytest.raises(ConfigError, match=message):
        parse_config({**TWO, "methods": methods})


def test_a_method_s_own_check_names_the_table():
    with pytest.raises(ConfigError, match=r"\[methods.tsm-rpm\] Expected `variant`"):
        parse_config(
            {"run": {"methods": ["tsm-rpm"]}, "methods": {"tsm-rpm": {"variant": "polar"}}}
        )


def test_a_method_s_settings_dataclass_is_a_table_of_its_own_and_sweeps():
    from tsmrpm import CPDConfig

    config = parse_config(
        {
            "run": {"methods": ["cpd"]},
            "methods": {"cpd": {"config": {"beta": [2.0, 3.0], "w": 0.1}}},
        }
    )

    assert config.sweep == (("methods.cpd.config.beta", (2.0, 3.0)),)
    first, second = (config.trial(k * len(config.grid)).methods[0] for k in (0, 1))
    assert first.config == CPDConfig(beta=2.0, w=0.1)
    assert second.config == CPDConfig(beta=3.0, w=0.1)
    again = BenchConfig.from_dict(config.to_dict())
    assert again.fingerprint() == config.fingerprint()
    assert again.trial(len(config.grid)).methods[0].config == second.config
    with pytest.raises(ConfigError, match=r"unknown key 'gamma' in \[methods.cpd.config\]"):
        parse_config({"run": {"methods": ["cpd"]}, "methods": {"cpd": {"config": {"gamma": 1}}}})
