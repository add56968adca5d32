import csv
import dataclasses
import json
from pathlib import Path

import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import BenchConfig, ConfigError, load_config, parse_config
from tsmrpm_bench.grid import PAPER_GRID, ROPE_STATE_COLUMNS, RopeState
from tsmrpm_bench.records import NodeObservation

STATE_COLUMNS = [c.name for c in ROPE_STATE_COLUMNS]
SETTING_COLUMNS = [*(c.name for c in NodeObservation.columns), "setting"]

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
PAPER = CONFIGS / "paper.toml"
SMOKE = CONFIGS / "smoke.toml"


def write_config(folder: Path, text: str, name: str = "bench.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_the_paper_config_is_the_full_7350_state_grid_with_both_methods():
    config = load_config(PAPER)

    assert config.task == "straighten"
    assert config.methods == ("tps-rpm", "tsm-rpm")
    assert config.trial_ids() == list(range(7350))
    assert config.grid == PAPER_GRID
    # Every value of paper.toml is the default, so the defaults are the paper's benchmark.
    assert config == BenchConfig()


def test_the_paper_grid_ranges_expand_to_exactly_the_paper_values():
    grid = load_config(PAPER).grid

    for axis in dataclasses.fields(PAPER_GRID):
        values = getattr(grid, axis.name)
        assert values == getattr(PAPER_GRID, axis.name), axis.name
        assert all(type(value) is float for value in values), axis.name
    assert grid.p0_x_m == (-0.2, -0.1, 0.0, 0.1, 0.2)
    assert grid.l0_m == (0.10, 0.14, 0.18, 0.22, 0.26, 0.30)
    assert grid.theta_c_deg == (45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0)


def test_the_smoke_config_is_a_small_subset_of_the_paper_benchmark():
    smoke = load_config(SMOKE)

    ids = smoke.trial_ids()
    assert 0 < len(ids) <= 24
    assert ids == sorted(set(ids))
    assert all(0 <= trial_id < 7350 for trial_id in ids)
    assert smoke == dataclasses.replace(load_config(PAPER), trials=tuple(ids))


def test_a_range_and_the_list_it_expands_to_give_the_same_grid():
    ranged = parse_config({"grid": {"theta0_deg": {"start": -45, "stop": 45, "step": 15}}})
    listed = parse_config({"grid": {"theta0_deg": [-45, -30, -15, 0, 15, 30, 45]}})

    assert ranged.grid == listed.grid == PAPER_GRID


def test_section_values_reach_the_library_and_simulation_configs():
    config = parse_config(
        {
            "run": {"seed": 3, "trials": [17, 3]},
            "observation": {"noise_std_m": 0.001, "drop_fraction": 0.1},
            "registration": {"rate": 0.9, "T0": 1},
            "simulation": {"settle_s": 0.2, "rope": {"segment_length_m": 0.03}},
            "grid": {"l0_m": [0.5]},  # allowed: the rope is now 60 cm long
        }
    )

    assert config.seed == 3
    assert config.trial_ids() == [3, 17]
    assert (config.observation.noise_std_m, config.observation.drop_fraction) == (0.001, 0.1)
    assert config.registration.rate == 0.9
    assert config.registration.T0 == 1.0 and type(config.registration.T0) is float
    assert config.simulation.settle_s == 0.2
    assert config.simulation.rope.segment_length_m == 0.03
    assert config.grid.l0_m == (0.5,)


def test_to_dict_is_plain_json_data():
    config = load_config(SMOKE)

    data = config.to_dict()

    assert json.loads(json.dumps(data)) == data
    assert data["trials"] == list(config.trials)
    assert data["simulation"]["rope"]["segments"] == 20


BAD_CONFIGS = {
    "unknown section": ("[runs]\nseed = 1\n", ["[runs]"]),
    "unknown key in [run]": ("[run]\nsed = 1\n", ["'sed'", "[run]"]),
    "unknown key in [registration]": (
        "[registration]\ntemperature = 0.1\n",
        ["'temperature'", "[registration]"],
    ),
    "unknown key in [simulation.rope]": (
        "[simulation.rope]\nlenght_m = 0.4\n",
        ["'lenght_m'", "simulation.rope"],
    ),
    "[simulation] rope not a table": ("[simulation]\nrope = 5\n", ["simulation.rope"]),
    "section not a table": ("run = 3\n", ["[run]", "table"]),
    "string seed": ('[run]\nseed = "x"\n', ["run.seed", "'x'"]),
    "fractional frames": ("[demonstration]\nframes = 2.5\n", ["demonstration.frames", "2.5"]),
    "bool for a number": ("[observation]\nnoise_std_m = true\n", ["observation.noise_std_m"]),
    "bool for a registration number": ("[registration]\nrate = true\n", ["registration.rate"]),
    "bool for an integer": (
        "[simulation]\nsolver_iterations = true\n",
        ["simulation.solver_iterations"],
    ),
    "integer for a bool": ("[registration]\nnormalize = 1\n", ["registration.normalize"]),
    "float for an integer": (
        "[registration]\nrotation_starts = 2.0\n",
        ["registration.rotation_starts"],
    ),
    "side longer than the rope": ("[grid]\nl0_m = [0.1, 0.5]\n", ["grid.l0_m", "0.5"]),
    "side as long as a shortened rope": (
        "[simulation.rope]\nsegment_length_m = 0.01\n",  # a 20 cm rope: L0 = 0.22 is too long
        ["grid.l0_m", "0.22"],
    ),
    "corner above 180 deg": ("[grid]\ntheta_c_deg = [90, 190]\n", ["grid.theta_c_deg", "190"]),
    "grid step of 0": (
        "[grid]\np0_x_m = { start = -0.2, stop = 0.2, step = 0 }\n",
        ["grid.p0_x_m", "step"],
    ),
    "grid range with stop below start": (
        "[grid]\np0_x_m = { start = 0.2, stop = -0.2, step = 0.1 }\n",
        ["grid.p0_x_m", "stop"],
    ),
    "grid range with a misspelt key": (
        "[grid]\nl0_m = { start = 0.1, stop = 0.3, stride = 0.04 }\n",
        ["grid.l0_m"],
    ),
    "empty grid axis": ("[grid]\nl0_m = []\n", ["grid.l0_m"]),
    "grid value twice": ("[grid]\nl0_m = [0.1, 0.1]\n", ["grid.l0_m", "twice"]),
    "trial id past the grid": ("[run]\ntrials = [0, 7350]\n", ["run.trials", "7350"]),
    "trial id past a smaller grid": (
        "[run]\ntrials = [1470]\n[grid]\np0_x_m = [0.0]\n",
        ["run.trials", "1470", "1470 states"],
    ),
    "negative trial id": ("[run]\ntrials = [-1]\n", ["run.trials", "-1"]),
    "trial id twice": ("[run]\ntrials = [3, 3]\n", ["run.trials", "twice"]),
    "unknown method": ('[run]\nmethods = ["tps-rpm", "icp"]\n', ["run.methods", "'icp'"]),
    "method twice": ('[run]\nmethods = ["tps-rpm", "tps-rpm"]\n', ["run.methods", "twice"]),
    "methods not a list": ('[run]\nmethods = "tps-rpm"\n', ["run.methods"]),
    "unknown task": ('[run]\ntask = "fold"\n', ["run.task", "'fold'"]),
    "one demonstration frame": ("[demonstration]\nframes = 1\n", ["demonstration.frames"]),
    "negative noise": ("[observation]\nnoise_std_m = -0.001\n", ["observation.noise_std_m"]),
    "infinite noise": ("[observation]\nnoise_std_m = inf\n", ["observation.noise_std_m"]),
    "every point dropped": ("[observation]\ndrop_fraction = 1.0\n", ["observation.drop_fraction"]),
    "registration rate out of range": ("[registration]\nrate = 1.5\n", ["[registration]", "rate"]),
    "negative time step": ("[simulation]\ntime_step_s = -1\n", ["[simulation]", "time_step_s"]),
    "rope of one segment": (
        "[simulation.rope]\nsegments = 1\n",
        ["[simulation.rope]", "segments"],
    ),
    "arm base of two numbers": (
        "[simulation]\nroot_arm_base = [0.0, 0.1]\n",
        ["simulation.root_arm_base"],
    ),
}


@pytest.mark.parametrize(("text", "fragments"), BAD_CONFIGS.values(), ids=BAD_CONFIGS.keys())
def test_config_errors_name_the_file_and_the_key(tmp_path, text, fragments):
    path = write_config(tmp_path, text)

    with pytest.raises(ConfigError) as raised:
        load_config(path)

    message = str(raised.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message


def test_a_missing_config_file_is_named(tmp_path):
    path = tmp_path / "nowhere.toml"

    with pytest.raises(ConfigError, match="no such config file") as raised:
        load_config(path)

    assert str(path) in str(raised.value)


@pytest.mark.parametrize(
    "content",
    [b"[run\nseed = 1\n", b"[run]\nseed = \n", b"[run]\nseed = 1\n# \xff\xfe not UTF-8\n"],
    ids=["unclosed table", "missing value", "not UTF-8"],
)
def test_a_config_that_is_not_toml_is_named(tmp_path, content):
    path = tmp_path / "broken.toml"
    path.write_bytes(content)

    with pytest.raises(ConfigError, match="TOML") as raised:
        load_config(path)

    assert str(path) in str(raised.value)


CLI_ERRORS = {
    "unknown section": ("[runs]\nseed = 1\n", [], "unknown section [runs]"),
    "not TOML": ("[run\n", [], "TOML"),
    "rope not a table": ("[simulation]\nrope = 5\n", [], "simulation.rope"),
    "trial id past the grid": ("", ["--trials", "3,7350"], "--trials"),
    "trial ids not numbers": ("", ["--trials", "3,x"], "--trials"),
}


@pytest.mark.parametrize(("text", "extra", "fragment"), CLI_ERRORS.values(), ids=CLI_ERRORS.keys())
def test_the_cli_reports_a_bad_config_in_one_line_with_exit_status_2(
    tmp_path, capsys, text, extra, fragment
):
    path = write_config(tmp_path, text)
    out = tmp_path / "out"

    code = main(["run", "--config", str(path), "--out", str(out), *extra])

    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("tsmrpm-bench: error: ")
    assert fragment in err
    assert "Traceback" not in err
    assert not out.exists()  # nothing was run or written


def test_the_cli_names_a_missing_config_file(tmp_path, capsys):
    path = tmp_path / "nowhere.toml"

    assert main(["run", "--config", str(path), "--out", str(tmp_path / "out")]) == 2

    err = capsys.readouterr().err
    assert str(path) in err
    assert "Traceback" not in err


def read_states(path: Path) -> tuple[list[str], list[dict]]:
    with path.open(newline="") as file:
        reader = csv.DictReader(file)
        return list(reader.fieldnames), list(reader)


def test_dry_run_writes_every_state_of_the_paper_grid_and_counts_the_trials(tmp_path, capsys):
    out = tmp_path / "out"

    code = main(["run", "--config", str(PAPER), "--out", str(out), "--dry-run"])

    assert code == 0
    assert "7350 trials x 2 methods = 14700 rows" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [".lock", "states.csv"]  # nothing simulated
    header, rows = read_states(out / "states.csv")
    assert header == ["trial_id", *STATE_COLUMNS, *SETTING_COLUMNS]
    assert header == [
        "trial_id", "p0_x_m", "p0_y_m", "theta0_deg", "l0_m", "theta_c_deg",
        "noise_std_m", "drop_fraction", "setting",
    ]  # fmt: skip
    assert {(row["noise_std_m"], row["drop_fraction"], row["setting"]) for row in rows} == {
        ("0.0", "0.0", "")
    }
    assert [int(row["trial_id"]) for row in rows] == list(range(7350))
    states = [RopeState(*(float(row[c]) for c in STATE_COLUMNS)) for row in rows]
    assert len(set(states)) == 7350
    assert states == PAPER_GRID.states()


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ([], list(load_config(SMOKE).trials)),
        (["--limit", "5"], list(load_config(SMOKE).trials)[:5]),
        (["--trials", "17,3"], [3, 17]),
    ],
    ids=["config trials", "limit", "trials"],
)
def test_dry_run_lists_the_chosen_subset(tmp_path, capsys, extra, expected):
    out = tmp_path / "out"

    assert main(["run", "--config", str(SMOKE), "--out", str(out), "--dry-run", *extra]) == 0

    assert f"{len(expected)} trials x 2 methods" in capsys.readouterr().out
    _, rows = read_states(out / "states.csv")
    assert [int(row["trial_id"]) for row in rows] == expected
    for row in rows:
        state = PAPER_GRID.state(int(row["trial_id"]))
        assert [float(row[c]) for c in STATE_COLUMNS] == [getattr(state, c) for c in STATE_COLUMNS]


def test_the_wind_config_varies_pose_and_shape_around_the_straight_training_rope():
    config = load_config(CONFIGS / "wind.toml")
    assert config.task == "wind" and len(config.grid) == 336
    assert config.methods == ("tps-rpm-anchored", "tsm-rpm-anchored", "tps-rpm", "tsm-rpm")
    assert config.grid.l0_m == (0.10, 0.14, 0.18, 0.22, 0.26, 0.30)  # the bend around the shaft
    assert min(config.grid.theta_c_deg) == 90 and max(config.grid.theta_c_deg) == 180


def test_the_cpd_config_covers_every_rope_shape_and_heading_with_four_methods():
    config = load_config(CONFIGS / "cpd.toml")
    assert config.methods == ("tps-rpm", "tsm-rpm", "cpd", "tsm-cpd")
    assert len(config.grid) == 294 and (config.grid.p0_x_m, config.grid.p0_y_m) == ((0.0,), (0.0,))
    assert config.grid.theta_c_deg == PAPER_GRID.theta_c_deg and config.grid.l0_m == PAPER_GRID.l0_m


def test_a_task_table_sets_the_task_s_own_fields():
    wind = parse_config({"run": {"task": "wind"}, "task": {"shaft_radius_m": 0.03}})
    assert wind.task_object.shaft_radius_m == 0.03
    assert wind.task_settings == (("shaft_radius_m", 0.03),)
    trial = wind.trial(0)
    nodes = trial.state.nodes(trial.simulation.rope.length_m, trial.simulation.rope.segments)
    from tsmrpm_bench.tasks import task_of

    assert task_of(trial).fixtures(nodes, trial.simulation)[0].radius_m == 0.03
    default = parse_config({"run": {"task": "wind"}})
    assert wind.fingerprint() != default.fingerprint()
    assert BenchConfig.from_dict(wind.to_dict()) == wind
    assert "task_settings" not in default.to_dict()  # older configs keep their config_id


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"shaft_radius": 0.03}, "unknown key 'shaft_radius' in \\[task\\]; the wind task's "
         "settings are shaft_height_m, shaft_radius_m$"),
        ({"shaft_radius_m": "wide"}, "task.shaft_radius_m must be a number, got 'wide'"),
        ({"shaft_radius_m": [0.02, 0.03]}, "task.shaft_radius_m lists several values; a "
         "task's settings are set, not swept"),
        ({"training_state": 1}, "task.training_state is a RopeState, which a config does not set"),
    ],
)  # fmt: skip
def test_a_task_table_names_what_it_cannot_set(table, match):
    with pytest.raises(ConfigError, match=match):
        parse_config({"run": {"task": "wind"}, "task": table})


def test_the_default_engine_leaves_the_fingerprint_as_it_was():
    named = parse_config({"simulation": {"engine": "pybullet"}})
    assert named.fingerprint() == parse_config({}).fingerprint()
    assert "engine" not in named.to_dict()["simulation"]
    with pytest.raises(
        ConfigError, match="simulation.engine must be one of mujoco, pybullet, got 'ode'"
    ):
        parse_config({"simulation": {"engine": "ode"}})
