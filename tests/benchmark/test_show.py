"""Replaying a trial: from a run folder with that run's config, and as a PNG strip."""

import json
import shutil

import numpy as np
from PIL import Image
from tsmrpm_bench.cli import main
from tsmrpm_bench.records import TIMING_COLUMNS
from tsmrpm_bench.run_folder import read_rows
from tsmrpm_bench.show import FRAME_SIZE, STRIP_FRAMES

SEVERED_BY_TPS_RPM = 517  # a smoke state where TPS-RPM's plan severs the rope


def _printed_row(out: str) -> dict[str, str]:
    cells = {}
    for line in out.splitlines():
        key, _, value = line.partition(" ")
        if key and not line.startswith("wrote"):
            cells[key] = value.strip()
    return cells


def test_show_replays_a_run_folder_s_trial_with_that_run_s_config(smoke_run, tmp_path, capsys):
    # The run's own config (its copy in run.json) and its demonstration, whatever the shipped
    # configs now say: the folder is moved away from the config file it was run with.
    run = tmp_path / "moved-run"
    shutil.copytree(smoke_run[0], run)
    _, rows = read_rows(run)
    for method in ("tps-rpm", "tsm-rpm"):
        capsys.readouterr()
        assert main(["show", str(run), "--trial", str(SEVERED_BY_TPS_RPM), "--method", method]) == 0
        printed = _printed_row(capsys.readouterr().out)
        (expected,) = [
            r for r in rows if r["trial_id"] == str(SEVERED_BY_TPS_RPM) and r["method"] == method
        ]
        for column, value in expected.items():
            if column not in TIMING_COLUMNS:
                assert printed[column] == value, column
    assert "demos" in {p.name for p in run.iterdir()}


def test_show_of_a_run_folder_refuses_what_is_not_one(tmp_path, capsys):
    assert main(["show", str(tmp_path), "--trial", "11"]) == 2
    assert "is not a run folder" in capsys.readouterr().err
    (tmp_path / "run.json").write_text(json.dumps({"config": {"run": {"task": "nope"}}}))
    assert main(["show", str(tmp_path), "--trial", "11"]) == 2
    assert "run.json" in capsys.readouterr().err
    assert main(["show", str(tmp_path), "--config", "smoke", "--trial", "11"]) == 2
    assert "not both" in capsys.readouterr().err


def test_the_strip_shows_a_severed_replay_s_own_frames(tmp_path, capsys):
    # Side by side with a replay that goes on, the one that severed early must not hold its
    # last frame down the strip.
    png = tmp_path / "strip.png"
    args = ["show", "--config", "smoke", "--trial", str(SEVERED_BY_TPS_RPM), "--view", "top"]
    assert main([*args, "--method", "tps-rpm,tsm-rpm", "--png", str(png)]) == 0

    strip = np.asarray(Image.open(png))
    width, height = FRAME_SIZE
    assert strip.shape[:2] == (STRIP_FRAMES * height, 2 * width)
    severed_column = [strip[k * height : (k + 1) * height, :width] for k in range(STRIP_FRAMES)]
    for above, below in zip(severed_column, severed_column[1:], strict=False):
        assert not np.array_equal(above, below)
