"""The camera observation through the harness: its config, its rows, and what it cannot see."""

import csv
import subprocess
import sys

import pytest
from tsmrpm_bench.camera import CameraObservation
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import BenchConfig, ConfigError, load_config, parse_config
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.run_folder import trials_frame
from tsmrpm_bench.trial import TrialRunner

from tests.benchmark.runs import REPO

SEVERED_BY_TPS_RPM = 517  # a grid state where TPS-RPM's plan overstretches the rope
CAMERA = {"run": {"task": "straighten", "methods": ["tps-rpm", "tsm-rpm"]}}


def _config(**camera):
    table = {**CAMERA, "observation": {"model": "camera", "camera": camera}}
    return parse_config(table, "<test>")


def test_the_camera_config_loads_by_name_with_its_settings_swept():
    config = load_config(REPO / "configs" / "camera.toml")
    assert isinstance(config.observation, CameraObservation)
    assert dict(config.sweep) == {
        "observation.depth_noise": (False, True),
        "observation.camera": ("nodes", "overhead", "oblique"),
    }
    assert len(config.trials) >= 300
    assert set(config.methods) == {"tps-rpm", "tsm-rpm", "cpd", "tsm-cpd"}
    # run.json's copy gives the same config back, fingerprint and all.
    again = BenchConfig.from_dict(config.to_dict())
    assert again == config and again.fingerprint() == config.fingerprint()


@pytest.mark.parametrize(
    ("camera", "match"),
    [
        ({"position": [0.2, 0.0, -0.1], "target": [0.2, 0.0, 0.0]}, "above the table"),
        ({"position": [0.2, 0.0, 0.0], "target": [0.2, 0.0, 0.0]}, "above the table"),
        ({"placement": "overhead", "width": 0}, "positive number of pixels"),
        ({"placement": "overhead", "height": 0}, "positive number of pixels"),
        ({"placement": "sideways"}, "`camera`"),
        ({"placement": "overhead", "zoom": 2}, "unknown key 'zoom'"),
        ({"position": [0.2, 0.0]}, r"\[x, y, z\]"),
        ({"placement": "overhead", "position": [0.0, 0.0, 1.0]}, "`position` and `target`"),
    ],
)
def test_a_camera_that_cannot_be_is_a_config_error(camera, match):
    with pytest.raises(ConfigError, match=match):
        _config(**camera)


@pytest.mark.parametrize(
    ("observation", "match"),
    [
        ({"depth_noise": "yes"}, "observation.depth_noise must be true or false"),
        ({"voxel_m": "fine"}, "observation.voxel_m must be a number"),
        ({"camera": {"fov_deg": "wide"}}, "observation.camera.fov_deg must be a number"),
        ({"camera": {"width": True}}, "observation.camera.width must be an integer"),
        ({"camera": "overhead"}, r"observation.camera must be a table"),
    ],
)
def test_a_camera_setting_of_the_wrong_type_is_named(observation, match):
    with pytest.raises(ConfigError, match=match):
        parse_config({**CAMERA, "observation": {"model": "camera", **observation}})


def test_camera_settings_need_the_camera_model_and_nodes_settings_the_nodes_model():
    with pytest.raises(ConfigError, match="observation.model = 'camera'"):
        parse_config({**CAMERA, "observation": {"camera": {"placement": "overhead"}}})
    with pytest.raises(ConfigError, match="noise_std_m is not a setting of the camera"):
        parse_config({**CAMERA, "observation": {"model": "camera", "noise_std_m": 0.01}})
    with pytest.raises(ConfigError, match="observation.model must be one of"):
        parse_config({**CAMERA, "observation": {"model": "lidar"}})


def test_a_camera_that_sees_no_rope_makes_unobserved_rows(tmp_path):
    # Looking at the table 2 m away from the rope: a clear camera, nothing of the rope in it.
    config = _config(position=[2.0, 2.0, 1.0], target=[2.0, 2.0, 0.0])
    demo = load_or_record(tmp_path, config.task, config.demo_frames, config.simulation)
    rows = TrialRunner(config, demo)(SEVERED_BY_TPS_RPM)
    assert {row.status for row in rows} == {"unobserved"}
    assert all("sees none of the rope" in row.error for row in rows)


def test_camera_rows_trace_the_rope_and_tsm_rpm_keeps_its_length(tmp_path):
    config = _config(placement="overhead")
    demo = load_or_record(tmp_path, config.task, config.demo_frames, config.simulation)
    rows = {row.method: row for row in TrialRunner(config, demo)(SEVERED_BY_TPS_RPM)}
    for row in rows.values():
        assert row.status == "ok" and row.camera == "overhead"
        assert row.cloud_points > 100  # hundreds of points where the nodes are 21
        assert row.trace_distance_m < 0.005 and row.trace_error == ""
    assert rows["tps-rpm"].overstretched and not rows["tsm-rpm"].overstretched


def _run(out, workers):
    trials = "517,7867,15217,29917,37267"  # nodes, overhead, oblique; with and without noise
    command = [sys.executable, "-m", "tsmrpm_bench.cli", "run", "--config", "camera"]
    result = subprocess.run(
        [*command, "--trials", trials, "--out", str(out), "--workers", str(workers)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    with (out / "trials.csv").open() as handle:
        return list(csv.DictReader(handle))


def test_the_camera_config_gives_the_same_rows_with_one_or_two_workers(tmp_path, capsys):
    one = _run(tmp_path / "one", 1)
    _run(tmp_path / "two", 2)
    assert len(one) == 5 * 4
    assert {row["status"] for row in one} == {"ok"}
    assert main(["compare", str(tmp_path / "one"), str(tmp_path / "two")]) == 0
    assert "identical apart from the timing columns" in capsys.readouterr().out
    noisy = [row for row in one if row["depth_noise"] == "True" and row["camera"] != "nodes"]
    exact = [row for row in one if row["depth_noise"] == "False" and row["camera"] != "nodes"]
    assert noisy and exact
    assert {r["trace_distance_m"] for r in noisy}.isdisjoint({r["trace_distance_m"] for r in exact})
    # The report reads the camera's columns by their cells: text, booleans, numbers.
    frame = trials_frame(tmp_path / "one")
    assert set(frame["camera"]) == {"nodes", "overhead", "oblique"}
    assert frame["depth_noise"].dtype == "boolean" and frame["trace_distance_m"].dtype == float
