"""The environments' rate diagnostic: one environment and vectors of two, on a few actions."""

from tsmrpm_bench.diagnostics.env_rate import main, measure


def test_the_rate_of_one_environment_and_of_vectors(capsys):
    figures = measure("tsmrpm/Straighten-v1", rounds=1, actions=4, envs=2)
    assert figures["single_steps_per_s"] > 0 and figures["episodes"] >= 1
    assert figures["sync_steps_per_s"] > 0 and figures["async_steps_per_s"] > 0
    assert figures["episode_actions_median"] >= 1
    assert main(["--rounds", "1", "--actions", "2", "--envs", "0"]) == 0
    assert "steps/s alone" in capsys.readouterr().out
