"""A task of several steps from outside the package: it runs through `run`, `report`,
`compare` and `show` with no edit to the package, its rows carry its own score column, and a
run killed in the middle of a trial reruns that trial whole on resume."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import load_config
from tsmrpm_bench.run_folder import read_rows

PLUGIN = Path(__file__).parent / "plugins" / "two_step_task.py"


@pytest.fixture
def config_file(tmp_path):
    path = tmp_path / "pull.toml"
    path.write_text(
        f'[run]\ntask = "pull-middle"\nmethods = ["tps-rpm", "tsm-rpm"]\nplugins = ["{PLUGIN}"]\n'
    )
    return path


@pytest.fixture
def two_step_run(config_file, tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--config", str(config_file), "--out", str(out), "--workers", "2"]) == 0
    return out


def test_its_trials_run_every_step_and_carry_its_score(two_step_run):
    columns, rows = read_rows(two_step_run)

    assert "middle_error_m" in columns and "distortion_m2" not in columns
    assert len(rows) == 3 * 2
    assert {row["status"] for row in rows} == {"ok"}
    assert {row["steps_done"] for row in rows} == {"2"}
    # Both methods bring the middle within 2 cm of where the teacher pulled it.
    assert all(0.0 <= float(row["middle_error_m"]) < 0.02 for row in rows)


def test_its_states_come_from_the_seed_not_the_grid(config_file):
    config = load_config(config_file)
    again = load_config(config_file)

    assert len(config.states) == 3 and config.trial_count() == 3
    assert config.trial(2).state == again.trial(2).state
    assert config.trial(0).state != config.trial(1).state
    assert all(abs(config.trial(k).state.p0_x_m) <= 0.05 for k in range(3))


def test_report_builds_its_table_from_the_task_scores(two_step_run, capsys):
    assert main(["report", str(two_step_run)]) == 0

    table = (two_step_run / "table1.md").read_text()
    assert "middle error (mm), mean ± sd" in table and "severed" in table
    assert "overstretched" not in table and "| paper |" not in table
    report = (two_step_run / "report.md").read_text()
    # A task without a reference (`Task.reference`) is not set beside the paper's Table I.
    assert "paper.toml" not in report and "The paper's rows" not in report
    assert "`middle_error_m`" in (two_step_run / "README.md").read_text()


def test_report_in_a_new_process_loads_the_run_s_plug_ins(two_step_run):
    # A process that has not imported the plug-in: run.json's [run] plugins bring its task.
    report = subprocess.run(
        [sys.executable, "-m", "tsmrpm_bench.cli", "report", str(two_step_run)],
        capture_output=True,
        text=True,
        timeout=600,
    )

    assert report.returncode == 0, report.stderr
    table = (two_step_run / "table1.md").read_text()
    assert "middle error (mm), mean ± sd" in table
    # The provenance names the config file the run was started from.
    assert f"with config {(two_step_run.parent / 'pull.toml').resolve()}" in table


def test_show_replays_a_plug_in_task_s_run_folder(two_step_run, capsys):
    # The run's plug-ins load before its config is read back from run.json.
    assert main(["show", str(two_step_run), "--trial", "1", "--method", "tsm-rpm"]) == 0
    assert "pull-middle" in capsys.readouterr().out


def test_compare_and_show_take_it(two_step_run, config_file, tmp_path, capsys):
    assert main(["compare", str(two_step_run), str(two_step_run)]) == 0
    printed = capsys.readouterr().out
    assert "rows identical" in printed
    assert "middle error (mm) +0 ± 0 (n=3" in printed  # the task's own score, compared

    png = tmp_path / "trial.png"
    code = main(
        ["show", "--config", str(config_file), "--trial", "1", "--method", "tsm-rpm",
         "--png", str(png)]
    )  # fmt: skip

    assert code == 0 and png.stat().st_size > 0
    printed = capsys.readouterr().out
    assert "middle_error_m" in printed and "steps_done" in printed


def test_a_run_killed_in_a_trial_reruns_it_whole(config_file, two_step_run, tmp_path):
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "tsmrpm_bench.cli", "run", "--config", str(config_file),
               "--out", str(out), "--workers", "1"]  # fmt: skip
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 300
    while _rows(out / "rows.csv") < 2:  # the first trial's two rows: the second is running
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=60)
    assert _rows(out / "rows.csv") < 6

    assert main(["run", "--config", str(config_file), "--out", str(out), "--resume"]) == 0

    assert main(["compare", str(two_step_run), str(out)]) == 0


def _rows(path: Path) -> int:
    if not path.exists():
        return 0
    with path.open(newline="") as file:
        return sum(1 for row in csv.DictReader(file) if None not in row.values())
