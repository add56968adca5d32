"""Both engines behind the one trial path: a config names its engine, and every part (the
sweep, the report, compare, the environments) runs on either, naming none."""

import dataclasses

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import ConfigError, parse_config
from tsmrpm_bench.engines import ENGINES, PyBullet, register_engine

from tests.benchmark.test_sweep import read_csv, without_timing

STATES = [11, 517, 1500, 2121, 4444, 7349]  # smoke states; in PyBullet TPS-RPM severs in 517, 2121


@pytest.fixture(scope="module")
def mujoco_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mujoco")
    config = folder / "mujoco.toml"
    config.write_text(
        f'[run]\nmethods = ["tps-rpm", "tsm-rpm"]\ntrials = {STATES}\n'
        '[simulation]\nengine = "mujoco"\n'
    )
    out = folder / "out"
    assert main(["run", "--config", str(config), "--out", str(out), "--workers", "2"]) == 0
    return config, out


def test_the_paper_s_trials_run_on_mujoco(mujoco_run):
    _, out = mujoco_run
    _, rows = read_csv(out / "trials.csv")
    assert len(rows) == 2 * len(STATES) and {row["status"] for row in rows} == {"ok"}
    tsm = [row for row in rows if row["method"] == "tsm-rpm"]
    tps = [row for row in rows if row["method"] == "tps-rpm"]
    assert not any(row["overstretched"] == "True" or row["severed"] == "True" for row in tsm)
    severed = {row["trial_id"] for row in tps if row["severed"] == "True"}
    overstretched = {row["trial_id"] for row in tps if row["overstretched"] == "True"}
    assert {"517", "2121"} <= severed <= overstretched  # as in PyBullet: an overstretching plan


def test_a_mujoco_run_gives_the_same_rows_on_one_worker(mujoco_run, tmp_path):
    config, out = mujoco_run
    again = tmp_path / "again"
    assert main(["run", "--config", str(config), "--out", str(again), "--workers", "1"]) == 0
    _, first = read_csv(out / "trials.csv")
    _, second = read_csv(again / "trials.csv")
    assert [without_timing(row) for row in first] == [without_timing(row) for row in second]


def test_a_mujoco_run_is_reported_with_its_trials_replayed_in_mujoco(mujoco_run):
    _, out = mujoco_run
    assert main(["report", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "simulation.engine = mujoco (paper.toml: none)" in report
    assert "renders no images" not in report
    final = out / "figures" / "final_shapes.png"
    assert final.exists() and final.stat().st_size > 10_000  # the renders, not an empty plot


def test_the_camera_observes_on_mujoco(tmp_path):
    config = tmp_path / "camera.toml"
    config.write_text(
        '[run]\nmethods = ["tsm-rpm"]\ntrials = [11]\n[simulation]\nengine = "mujoco"\n'
        '[observation]\nmodel = "camera"\n[observation.camera]\nplacement = "overhead"\n'
    )
    out = tmp_path / "out"
    assert main(["run", "--config", str(config), "--out", str(out)]) == 0
    _, rows = read_csv(out / "trials.csv")
    assert [row["status"] for row in rows] == ["ok"]
    assert int(rows[0]["cloud_points"]) > 20 and float(rows[0]["trace_distance_m"]) < 0.01


def test_a_setting_of_one_engine_is_refused_in_a_config_of_the_other():
    with pytest.raises(ConfigError, match="simulation.solver_iterations is a setting of the "
                       "pybullet engine, and this config's engine is mujoco"):  # fmt: skip
        parse_config({"simulation": {"engine": "mujoco", "solver_iterations": 20}})
    with pytest.raises(ConfigError, match="rope.rolling_friction is a setting of the pybullet"):
        parse_config({"simulation": {"engine": "mujoco", "rope": {"rolling_friction": 0.01}}})
    shared = parse_config({"simulation": {"engine": "mujoco", "rope": {"joint_damping": 2e-4}}})
    assert shared.simulation.rope.joint_damping == 2e-4  # a setting both engines use


def test_a_camera_on_an_engine_that_renders_nothing_is_refused():
    if "blind-pybullet" not in ENGINES.names():
        register_engine(dataclasses.replace(PyBullet(), name="blind-pybullet", renders=False))
    with pytest.raises(ConfigError, match="the camera observation renders the scene"):
        parse_config(
            {"simulation": {"engine": "blind-pybullet"}, "observation": {"model": "camera"}}
        )


def test_the_environment_runs_on_mujoco():
    import tsmrpm_bench.envs  # noqa: F401 - registers the ids

    config = parse_config(
        {"run": {"methods": ["tsm-rpm"], "trials": [11, 517]}, "simulation": {"engine": "mujoco"}}
    )
    env = gymnasium.make("tsmrpm/Straighten-v1", config=config, render_mode="rgb_array")
    try:
        check_env(env.unwrapped)
        env.reset(seed=0)
        assert env.render().shape[2] == 3
    finally:
        env.close()


def test_without_mujoco_a_mujoco_config_says_which_extra_to_install(tmp_path):
    # The interpreter as it would be without the mujoco extra: `import mujoco` fails.
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "from tsmrpm_bench.cli import main\n"
        f"raise SystemExit(main(['run', '--config', 'paper-mujoco', '--out', {str(tmp_path)!r}, "
        "'--limit', '1']))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )

    assert result.returncode == 2
    assert "pip install 'tsmrpm[mujoco]'" in result.stderr
    said = [line for line in result.stderr.splitlines() if "build time" not in line]
    assert len(said) == 1 and "Traceback" not in result.stderr  # one line (and PyBullet's banner)


def test_a_killed_mujoco_run_resumes_to_the_rows_of_an_uninterrupted_one(mujoco_run, tmp_path):
    from tests.benchmark.runs import run_killed_after_rows

    config, out = mujoco_run
    again = tmp_path / "again"
    args = ("--config", str(config), "--out", str(again), "--workers", "2")
    assert run_killed_after_rows(*args, rows=4, out=again) != 0
    assert main(["run", *args, "--resume"]) == 0
    _, first = read_csv(out / "trials.csv")
    _, resumed = read_csv(again / "trials.csv")
    assert [without_timing(row) for row in resumed] == [without_timing(row) for row in first]
