"""The sweep end to end: real PyBullet trials in worker processes, real files.

Every simulated state costs about a second of CPU, so the 24-state smoke run happens once
(a session fixture in conftest.py) and the other tests run a handful of states or reuse its output.
"""

import csv
import json
import math
import os
import re
import shutil
import signal
import subprocess
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime
from pathlib import Path

import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import load_config
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS
from tsmrpm_bench.records import TIMING_COLUMNS
from tsmrpm_bench.run_folder import compiled_for
from tsmrpm_bench.sweep import process_pool, run_sweep
from tsmrpm_bench.tasks import TASKS, columns_of

from tests.benchmark.runs import (
    CRASHING_TRIAL,
    REPO,
    SMOKE,
    CrashingRunner,
    bench,
    data_lines,
    run_killed_after_rows,
)

COLUMNS = [column.name for column in columns_of(TASKS.get("straighten"))]
STATE_COLUMNS = [column.name for column in ROPE_STATE_COLUMNS]
SMOKE_STATES = 24
METHODS = ("tps-rpm", "tsm-rpm")
ROPE_LENGTH_M = 0.40


def read_csv(path: Path) -> tuple[list[str], list[dict]]:
    with path.open(newline="") as file:
        reader = csv.DictReader(file)
        return list(reader.fieldnames or []), list(reader)


def key(row: dict) -> tuple[int, str]:
    return int(row["trial_id"]), row["method"]


def without_timing(row: dict) -> dict:
    return {column: value for column, value in row.items() if column not in TIMING_COLUMNS}


def by_key(rows: list[dict]) -> dict[tuple[int, str], dict]:
    return {key(row): without_timing(row) for row in rows}


@pytest.fixture(scope="module")
def smoke_rows(smoke_run):
    out, _ = smoke_run
    return by_key(read_csv(out / "trials.csv")[1])


def test_smoke_run_exits_0_and_reports_its_rows(smoke_run):
    _, result = smoke_run

    assert result.returncode == 0
    assert f"{SMOKE_STATES} trials x 2 methods" in result.stdout
    assert "48 rows (ok 48)" in result.stdout
    assert "Traceback" not in result.stderr


def test_smoke_trials_csv_has_every_state_and_method_sorted(smoke_run):
    out, _ = smoke_run

    header, rows = read_csv(out / "trials.csv")

    assert header == list(COLUMNS)
    assert len(rows) == SMOKE_STATES * len(METHODS)
    ids = list(load_config(SMOKE).trials)
    assert [key(row) for row in rows] == [(t, m) for t in ids for m in METHODS]
    bad = [(key(row), row["status"], row["error"]) for row in rows if row["status"] != "ok"]
    assert bad == []
    assert all(row["error"] == "" and row["task"] == "straighten" for row in rows)


def test_smoke_states_are_those_of_their_trial_ids(smoke_run):
    out, _ = smoke_run
    grid = load_config(SMOKE).grid

    for row in read_csv(out / "trials.csv")[1]:
        state = grid.state(int(row["trial_id"]))
        assert [float(row[c]) for c in STATE_COLUMNS] == [getattr(state, c) for c in STATE_COLUMNS]


def test_tsm_rpm_never_overstretches_and_tps_rpm_sometimes_does(smoke_run):
    out, _ = smoke_run
    assert load_config(SMOKE).simulation.rope.length_m == pytest.approx(ROPE_LENGTH_M)
    rows = read_csv(out / "trials.csv")[1]
    tps = [row for row in rows if row["method"] == "tps-rpm"]
    tsm = [row for row in rows if row["method"] == "tsm-rpm"]

    for row in rows:
        assert row["overstretched"] == str(float(row["max_gripper_distance_m"]) > ROPE_LENGTH_M), (
            key(row)
        )
    assert all(row["overstretched"] == "False" for row in tsm)
    assert all(float(row["max_gripper_distance_m"]) <= ROPE_LENGTH_M for row in tsm)
    assert all(row["severed"] == "False" for row in tsm)
    overstretched = sum(row["overstretched"] == "True" for row in tps)
    assert 0 < overstretched < len(tps)


def test_smoke_measurements_are_in_range(smoke_run):
    out, _ = smoke_run

    for row in read_csv(out / "trials.csv")[1]:
        for column in ("distortion_m2", "paper_distortion_m2"):
            distortion = float(row[column])
            assert math.isfinite(distortion) and distortion >= 0, key(row)
        assert 0 < float(row["registration_s"]) < 60, key(row)
        assert 0 < float(row["wall_s"]) < 600, key(row)
        assert 1 <= int(row["grasp_index"]) <= 20, key(row)
        assert int(row["sim_steps"]) > 0, key(row)
        assert float(row["max_executed_distance_m"]) > 0, key(row)
        assert 0 <= float(row["ik_max_error_m"]) <= 1e-3, key(row)
        severed, frame = row["severed"], row["severed_frame"]
        assert severed in ("True", "False"), key(row)
        assert (severed == "True") == (frame != "" and int(frame) >= 0), key(row)


def test_rows_csv_holds_each_row_once(smoke_run):
    out, _ = smoke_run

    header, rows = read_csv(out / "rows.csv")

    assert header == list(COLUMNS)
    keys = [key(row) for row in rows]
    assert len(keys) == len(set(keys)) == SMOKE_STATES * len(METHODS)
    assert by_key(rows) == by_key(read_csv(out / "trials.csv")[1])


def test_run_json_records_config_provenance_and_statuses(smoke_run):
    out, _ = smoke_run

    info = json.loads((out / "run.json").read_text())

    assert info["config"] == load_config(SMOKE).to_dict()
    assert set(info["versions"]) >= {"tsmrpm", "numpy", "scipy", "numba", "pybullet"}
    assert all(version != "not installed" for version in info["versions"].values())
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    assert re.fullmatch(r"[0-9a-f]{40}", info["git_commit"])
    assert info["git_commit"] == head
    assert info["machine"]["cpu_count"] == os.cpu_count()
    assert info["machine"]["cpu"] == compiled_for() != ""
    started = datetime.fromisoformat(info["started"])
    finished = datetime.fromisoformat(info["finished"])
    assert started <= finished
    assert info["statuses"] == {"ok": SMOKE_STATES * len(METHODS)}
    assert info["workers"] == 2
    assert info["trials_requested"] == info["trials_run"] == SMOKE_STATES


def test_the_demonstration_is_saved_with_the_run(smoke_run):
    out, _ = smoke_run

    assert (out / "demos" / "straighten.npz").is_file()


def test_one_and_two_workers_give_identical_rows(tmp_path, smoke_rows):
    ids = (11, 1500, 4001, 7000)
    out = tmp_path / "out"

    result = bench(
        "--config", str(SMOKE), "--out", str(out), "--workers", "1",
        "--trials", ",".join(map(str, ids)),
    )  # fmt: skip

    assert result.returncode == 0, result.stderr
    rows = by_key(read_csv(out / "trials.csv")[1])
    assert list(rows) == [(t, m) for t in ids for m in METHODS]
    for row_key, row in rows.items():
        assert row == smoke_rows[row_key], row_key


def test_a_run_killed_with_sigkill_resumes_to_the_uninterrupted_rows(tmp_path, smoke_rows):
    ids = (234, 517, 1111, 2121, 4444, 6222)
    out = tmp_path / "out"
    args = ["--config", str(SMOKE), "--out", str(out), "--trials", ",".join(map(str, ids))]
    returncode = run_killed_after_rows(*args, "--workers", "1", out=out)
    assert returncode == -signal.SIGKILL
    killed_at = data_lines(out / "rows.csv")
    assert 2 <= killed_at < len(ids) * len(METHODS)
    assert not (out / "trials.csv").exists()

    result = bench(*args, "--workers", "2", "--resume")

    assert result.returncode == 0, result.stderr
    info = json.loads((out / "run.json").read_text())
    assert info["trials_already_done"] >= 1
    done = info["trials_already_done"]
    assert f"{done} of {len(ids)} trials already done, running the other {len(ids) - done}" in (
        result.stdout
    )
    assert info["command"][:2] == ["tsmrpm-bench", "run"] and "--resume" in info["command"]
    assert info["trials_already_done"] + info["trials_run"] == len(ids)
    assert info["statuses"] == {"ok": len(ids) * len(METHODS)}
    header, rows = read_csv(out / "trials.csv")
    assert header == list(COLUMNS)
    assert [key(row) for row in rows] == [(t, m) for t in ids for m in METHODS]
    for row in rows:
        assert without_timing(row) == smoke_rows[key(row)], key(row)
    logged = [key(row) for row in read_csv(out / "rows.csv")[1]]
    assert len(logged) == len(set(logged)) == len(ids) * len(METHODS)


def copy_of(smoke_run, tmp_path) -> Path:
    out, _ = smoke_run
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    return copy


def test_a_second_run_into_the_same_folder_needs_resume(smoke_run, tmp_path, capsys):
    out = copy_of(smoke_run, tmp_path)
    before = {name: (out / name).read_bytes() for name in ("rows.csv", "trials.csv", "run.json")}

    code = main(["run", "--config", str(SMOKE), "--out", str(out), "--workers", "1"])

    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("tsmrpm-bench: error: ")
    assert "--resume" in err
    assert "Traceback" not in err
    assert {name: (out / name).read_bytes() for name in before} == before


def test_resuming_a_finished_run_runs_nothing(smoke_run, tmp_path, capsys):
    out = copy_of(smoke_run, tmp_path)
    rows_before = (out / "rows.csv").read_bytes()
    trials_before = (out / "trials.csv").read_bytes()

    code = main(["run", "--config", str(SMOKE), "--out", str(out), "--resume"])

    assert code == 0
    printed = capsys.readouterr().out
    assert "24 of 24 trials already done, running the other 0" in printed
    assert "ran 0 trials" in printed
    assert (out / "rows.csv").read_bytes() == rows_before
    assert (out / "trials.csv").read_bytes() == trials_before
    info = json.loads((out / "run.json").read_text())
    assert info["trials_run"] == 0
    assert info["trials_already_done"] == SMOKE_STATES
    assert info["statuses"] == {"ok": SMOKE_STATES * len(METHODS)}


def test_resuming_a_few_of_the_trials_keeps_every_row_of_the_folder(smoke_run, tmp_path, capsys):
    out = copy_of(smoke_run, tmp_path)
    trials_before = (out / "trials.csv").read_bytes()
    _, rows = read_csv(out / "trials.csv")
    two = sorted({int(row["trial_id"]) for row in rows})[:2]

    code = main(["run", "--config", str(SMOKE), "--out", str(out), "--resume",
                 "--trials", ",".join(map(str, two))])  # fmt: skip

    assert code == 0
    printed = capsys.readouterr().out
    kept = SMOKE_STATES - 2
    assert f"2 of 2 trials already done, running the other 0; {kept} more trials" in printed
    assert (out / "trials.csv").read_bytes() == trials_before
    assert json.loads((out / "run.json").read_text())["trials_kept_beyond_requested"] == kept
    assert main(["report", str(out)]) == 0
    assert f"{SMOKE_STATES} states" in (out / "report.md").read_text()


def test_the_report_of_some_trials_says_how_many_of_the_config_s_states_it_covers(
    smoke_run, tmp_path
):
    out = tmp_path / "some"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")  # the same demonstration
    _, rows = read_csv(smoke_run[0] / "trials.csv")
    two = sorted({int(row["trial_id"]) for row in rows})[:2]
    run = ["run", "--config", str(SMOKE), "--out", str(out), "--trials", ",".join(map(str, two))]

    assert main(run) == 0 and main(["report", str(out)]) == 0

    table = " ".join((out / "table1.md").read_text().split())
    assert f"covers 2 of the {SMOKE_STATES} states its config names" in table
    assert f"with config smoke (config_id {load_config(SMOKE).fingerprint()})" in table


def test_resuming_with_another_config_is_refused(smoke_run, tmp_path, capsys):
    out = copy_of(smoke_run, tmp_path)
    rows_before = (out / "rows.csv").read_bytes()
    other = tmp_path / "other.toml"
    trials = ", ".join(map(str, load_config(SMOKE).trials))
    other.write_text(f"[run]\ntrials = [{trials}]\nseed = 1\n")  # the smoke states, reseeded

    code = main(["run", "--config", str(other), "--out", str(out), "--resume"])

    assert code == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "another config" in err
    assert f"run.json: {SMOKE.resolve()}" in err and "differing in seed" in err
    assert "Traceback" not in err
    assert (out / "rows.csv").read_bytes() == rows_before


def test_trials_that_raise_become_error_rows(smoke_run, tmp_path, capsys):
    # Dropping 99% of the observed points leaves trial 11 with the root alone, and both
    # methods' registration needs a target of 3 points to carry its 2D TPS: both raise
    # ValueError while planning.
    config = tmp_path / "sparse.toml"
    config.write_text("[run]\ntrials = [11]\n\n[observation]\ndrop_fraction = 0.99\n")
    out = tmp_path / "out"
    smoke_out, _ = smoke_run
    # The simulation settings are the smoke run's, so its saved demonstration is reused.
    shutil.copytree(smoke_out / "demos", out / "demos")

    code = main(["run", "--config", str(config), "--out", str(out), "--workers", "1"])

    assert code == 0
    assert "2 rows (error 2)" in capsys.readouterr().out
    header, rows = read_csv(out / "trials.csv")
    assert header == list(COLUMNS)
    assert [key(row) for row in rows] == [(11, m) for m in METHODS]
    state = load_config(SMOKE).grid.state(11)
    for row in rows:
        assert row["status"] == "error" and row["error"].startswith("ValueError: ")
        assert "`target` to have at least 3 points" in row["error"]
        assert row["distortion_m2"] == row["grasp_index"] == row["sim_steps"] == ""
    for row in rows:
        assert [float(row[c]) for c in STATE_COLUMNS] == [getattr(state, c) for c in STATE_COLUMNS]
        assert float(row["wall_s"]) >= 0
    info = json.loads((out / "run.json").read_text())
    assert info["statuses"] == {"error": 2}


def test_a_plan_grasping_the_held_root_is_not_executed(smoke_run, tmp_path, capsys):
    plugin = Path(__file__).parent / "plugins" / "root_grasp.py"
    config = tmp_path / "root.toml"
    config.write_text(
        f'[run]\ntrials = [11]\nmethods = ["tps-rpm-root-grasp"]\nplugins = ["{plugin}"]\n'
    )
    out = tmp_path / "out"
    smoke_out, _ = smoke_run
    shutil.copytree(smoke_out / "demos", out / "demos")

    assert main(["run", "--config", str(config), "--out", str(out), "--workers", "1"]) == 0

    assert "1 rows (unplannable 1)" in capsys.readouterr().out
    _, rows = read_csv(out / "trials.csv")
    (row,) = rows
    assert row["status"] == "unplannable" and "grasps the root" in row["error"]
    assert row["grasp_index"] == "0" and row["sim_steps"] == ""
    assert row["overstretched"] in ("False", "True") and row["distortion_m2"] == ""


def _dying_worker_pool(workers):
    """The sweep's process pool, whose workers die on CRASHING_TRIAL."""
    pool = process_pool(workers)
    pool.submit = lambda runner, *args: ProcessPoolExecutor.submit(
        pool, CrashingRunner(runner.config, runner.demonstration), *args
    )
    return pool


def test_a_worker_that_dies_costs_only_its_trial(smoke_run, smoke_rows, tmp_path):
    config = load_config(SMOKE)
    ids = [11, CRASHING_TRIAL, 4001]
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")

    info = run_sweep(config, out, ids, workers=2, executor_factory=_dying_worker_pool)

    assert_only_the_crashing_state_died(out, ids, info, smoke_rows)


def assert_only_the_crashing_state_died(out: Path, ids, info: dict, smoke_rows: dict) -> None:
    """CRASHING_TRIAL's rows say its worker died; the others' are the smoke run's."""
    rows = read_csv(out / "trials.csv")[1]
    assert [key(row) for row in rows] == [(t, m) for t in ids for m in METHODS]
    for row in rows:
        if int(row["trial_id"]) == CRASHING_TRIAL:
            assert row["status"] == "worker_died" and "worker process died" in row["error"]
        else:
            assert without_timing(row) == smoke_rows[key(row)]
    assert info["statuses"] == {"ok": 4, "worker_died": 2}


def test_no_module_but_the_run_folder_names_a_file_of_the_run_folder():
    import re

    benchmark = Path(__file__).resolve().parents[2] / "benchmark"
    names = r'(?:"rows\.csv"|"trials\.csv"|"states\.csv"|"run\.json"|"demos"|\{task\}\.npz)'
    path_use = re.compile(rf"/\s*{names}|{names}\s*\)|f\"\{{task\}}\.npz\"")
    # ... nor takes its names of them (the constants ROWS, TRIALS, STATES, RUN, DEMOS).
    constants = re.compile(r"\b(?:ROWS|TRIALS|STATES|RUN|DEMOS)\b")
    naming = {}
    for path in benchmark.rglob("*.py"):
        if path.name == "run_folder.py":
            continue
        text = path.read_text()
        imported = re.findall(r"from tsmrpm_bench\.run_folder import (\(.*?\)|[^\n]*)", text, re.S)
        uses = path_use.findall(text) + [c for i in imported for c in constants.findall(i)]
        if uses or "folder.ROWS" in text or "folder.RUN" in text:
            naming[str(path.relative_to(benchmark))] = uses
    assert not naming, naming
