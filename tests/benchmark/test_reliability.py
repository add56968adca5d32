"""The harness under faults and absurd input: every expected failure is one line and exit
status 2, nothing is lost, no worker outlives its run, no run mixes with another."""

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import load_config
from tsmrpm_bench.grid import ROPE_STATE_COLUMNS
from tsmrpm_bench.records import NodeObservation
from tsmrpm_bench.sweep import _round

from tests.benchmark.runs import REPO, SMOKE, bench, bench_command, data_lines
from tests.benchmark.test_sweep import read_csv, without_timing

METHODS = ("tps-rpm", "tsm-rpm")
STATE_COLUMNS = [column.name for column in ROPE_STATE_COLUMNS]
SETTING_COLUMNS = [*(column.name for column in NodeObservation.columns), "setting"]


def refused(argv: list[str], capsys) -> str:
    """Run the CLI in this process; assert exit status 2 and a one-line message; return it."""
    try:
        code = main(argv)
    except SystemExit as exit:  # argparse's refusals
        code = exit.code
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("tsmrpm-bench")]
    assert len(lines) == 1, err
    return err


def toml(tmp_path: Path, text: str) -> str:
    path = tmp_path / "config.toml"
    path.write_text(text)
    return str(path)


# Config keys and values out of their bounds: refused before anything is allocated or run.
CONFIGS = [
    ("[grid]\np0_x_m = {start = 0.0, stop = 1.0, step = 1e-21}\n", "at most 10000"),
    ("[grid]\np0_x_m = {start = 0.0, stop = 1.0, step = 1e-320}\n", "at most 10000"),
    (
        "[grid]\n"
        + "".join(
            f"{axis} = {{start = 0.1, stop = 0.3, step = 0.0001}}\n"
            for axis in ("l0_m", "theta_c_deg")
        ),
        "at most 1000000",
    ),
    ("[demonstration]\nframes = 100000000\n", "demonstration.frames must be <= 1000"),
    ("[grid]\np0_x_m = [1000.0]\n", "grid.p0_x_m must lie in [-0.5, 0.5]"),
    ("[grid]\ntheta0_deg = [1e300]\n", "grid.theta0_deg must lie in [-180.0, 180.0]"),
    ("[observation]\nnoise_std_m = 5.0\n", "observation.noise_std_m must be <= 0.1"),
    ("[observation]\ndrop_fraction = 1.0\n", "observation.drop_fraction must be below 1"),
    ("[run]\nseed = -1\n", "run.seed must be >= 0"),
    ("[run]\ntrials = [7350]\n", "run.trials has id 7350"),
    ("[run]\nmethods = ['tps-rpm', 'nope']\n", "run.methods must be one of"),
    ("[grid]\nl0_m = [0.5]\n", "grid.l0_m must lie strictly between 0 and the rope length"),
    ("[simulation]\nsolver_iterations = 0\n", "SimConfig.solver_iterations"),
    ("[registration]\nrate = 1.5\n", "RPMConfig.rate"),
    ("[registration]\nrotation_starts = 1000000\n", "RPMConfig.rotation_starts"),
    ("[registration]\nrate = 0.99999999\n", "annealing"),
    ("[registration]\nlam0 = 1e308\n", "RPMConfig.lam0"),
    ("[simulation]\ntime_step_s = 1e-9\n", "SimConfig.time_step_s must lie in [0.0001, 0.05]"),
    ("[simulation]\nsettle_s = 1e6\n", "SimConfig.settle_s must lie in [0, 10]"),
    ("[simulation]\nsolver_iterations = 100000\n", "SimConfig.solver_iterations"),
    ("[simulation.rope]\nsegments = 100000\n", "RopeConfig.segments"),
    ("[simulation.rope]\nsegment_length_m = 1.0\n", "RopeConfig.segment_length_m must lie"),
    ("[grid\n", "cannot read it as TOML"),
]


@pytest.mark.parametrize(("text", "message"), CONFIGS)
def test_a_config_out_of_bounds_is_refused_naming_the_key(text, message, tmp_path, capsys):
    config = toml(tmp_path, text)
    err = refused(["run", "--config", config, "--dry-run", "--out", str(tmp_path / "o")], capsys)
    assert message in err
    assert not (tmp_path / "o").exists()


# Options that cannot be used: refused by the parser or by the command, before any work.
OPTIONS = [
    (["run", "--workers", "1000"], "expected at most 256"),
    (["run", "--workers", "0"], "expected a positive integer"),
    (["run", "--scheduler-timeout", "100000"], "expected at most 3600"),
    (["run", "--trials", "3,x"], "--trials must be comma-separated"),
    (["run", "--trials", "7350"], "--trials must name ids in 0..7349"),
    (["run", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --executor dask"),
    (["run", "--config", "no-such-config"], "no-such-config"),
    (["show", "--trial", "99999"], "trial_id"),
    (["show", "--trial", "1", "--method", "nope"], "nope"),
    (["perf", "--trials", "1000"], "expected at most 100"),
    (["registration-quality", "--workers", "100000"], "expected at most 256"),
    (["compare", "/no/such/run", "/no/such/other"], "does not exist"),
]


@pytest.mark.parametrize(("argv", "message"), OPTIONS)
def test_an_unusable_option_is_one_line_and_exit_2(argv, message, capsys):
    assert message in refused(argv, capsys)


def test_an_output_folder_that_is_a_file_or_under_one_is_refused(tmp_path, capsys):
    file = tmp_path / "file"
    file.write_text("x")
    config = ["--config", str(SMOKE)]
    assert "is a file" in refused(["run", *config, "--out", str(file)], capsys)
    err = refused(["run", *config, "--dry-run", "--out", str(file / "sub")], capsys)
    assert "cannot create the output folder" in err


# --- report: what it cannot read is refused, with a message naming the file ---------------


def damaged(smoke_run, tmp_path, damage) -> Path:
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    damage(out)
    return out


def _cut_mid_row(out: Path) -> None:
    data = (out / "trials.csv").read_bytes()
    (out / "trials.csv").write_bytes(data[: data.rfind(b",", 0, len(data) // 2)])


def _drop_column(out: Path) -> None:
    with (out / "trials.csv").open(newline="") as file:
        rows = list(csv.DictReader(file))
    with (out / "trials.csv").open("w", newline="") as file:
        columns = [c for c in rows[0] if c != "severed"]
        writer = csv.DictWriter(file, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _other_task(out: Path) -> None:
    text = (out / "trials.csv").read_text().splitlines(keepends=True)
    text[1] = text[1].replace(",straighten,", ",wind,")
    (out / "trials.csv").write_text("".join(text))


def _as_directory(out: Path) -> None:
    (out / "trials.csv").unlink()
    (out / "trials.csv").mkdir()


REPORT_DAMAGE = [
    ("cut mid-row", _cut_mid_row, "cells, the header 27: the file was cut short"),
    (
        "cut in its last cell",
        lambda out: (out / "trials.csv").write_bytes((out / "trials.csv").read_bytes()[:-3]),
        "ends in the middle of a line",
    ),
    ("empty", lambda out: (out / "trials.csv").write_text(""), "is empty"),
    ("binary", lambda out: (out / "trials.csv").write_bytes(bytes(range(256))), "not a text CSV"),
    ("a directory", _as_directory, "is not a file"),
    ("missing column", _drop_column, "lacks the columns severed"),
    ("garbled run.json", lambda out: (out / "run.json").write_text("{garbled"), "run.json"),
    ("run.json a list", lambda out: (out / "run.json").write_text("[]"), "run.json"),
    (
        "corrupt demonstration",
        lambda out: (out / "demos" / "straighten.npz").write_bytes(b"PK\x03\x04broken"),
        "straighten.npz is not a readable demonstration",
    ),
    ("rows of two tasks", _other_task, "tasks straighten, wind"),
]


@pytest.mark.parametrize(
    ("damage", "message"),
    [pytest.param(d, m, id=name) for name, d, m in REPORT_DAMAGE],
)
def test_report_refuses_what_it_cannotread_csv(damage, message, smoke_run, tmp_path, capsys):
    out = damaged(smoke_run, tmp_path, damage)
    assert message in refused(["report", str(out)], capsys)
    assert not (out / "report.md").exists()


def test_report_counts_the_rows_it_leaves_out_of_a_mean(smoke_run, tmp_path):
    def blank_distortions(out: Path) -> None:
        text = (out / "trials.csv").read_text().splitlines(keepends=True)
        header = text[0].rstrip("\n").split(",")
        column = header.index("distortion_m2")
        for index in (1, 3, 5):  # three ok rows of tps-rpm lose their distortion
            cells = text[index].rstrip("\n").split(",")
            cells[column] = ""
            text[index] = ",".join(cells) + "\n"
        (out / "trials.csv").write_text("".join(text))

    out = damaged(smoke_run, tmp_path, blank_distortions)
    assert main(["report", str(out)]) == 0
    lines = (out / "table1.md").read_text().splitlines()
    tps = next(line for line in lines if line.startswith("| TPS-RPM | this run"))
    tsm = next(line for line in lines if line.startswith("| TSM-RPM | this run"))
    assert "(n=21)" in tps
    assert "(n=" not in tsm


def test_a_report_of_only_failed_rows_shows_no_nan(smoke_run, tmp_path):
    def fail_everything(out: Path) -> None:
        with (out / "trials.csv").open(newline="") as file:
            rows = list(csv.DictReader(file))
        for row in rows:
            row.update(status="error", error="planning failed", distortion_m2="")
            row.update(paper_distortion_m2="", registration_s="")
        with (out / "trials.csv").open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    out = damaged(smoke_run, tmp_path, fail_everything)
    assert main(["report", str(out)]) == 0
    for name in ("table1.md", "report.md"):
        assert not re.search(r"\bnan\b", (out / name).read_text().lower()), name
    assert "no distortion measured" in (out / "report.md").read_text()


# --- run folders: one run at a time, of one config --------------------------------------


def _other_config(tmp_path: Path) -> str:
    trials = ", ".join(map(str, load_config(SMOKE).trials))
    return toml(tmp_path, f"[run]\ntrials = [{trials}]\nseed = 1\n")  # reseeded smoke states


def test_resuming_rows_of_another_config_without_run_json_is_refused(smoke_run, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    (out / "run.json").unlink()
    rows_before = (out / "rows.csv").read_bytes()

    other = _other_config(tmp_path)
    err = refused(["run", "--config", other, "--out", str(out), "--resume"], capsys)

    assert "rows.csv line 2 is a row of another run" in err
    assert (out / "rows.csv").read_bytes() == rows_before
    assert not (out / "run.json").exists()


def test_rows_without_run_json_resume_under_their_own_config(smoke_run, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    (out / "run.json").unlink()

    assert main(["run", "--config", str(SMOKE), "--out", str(out), "--resume"]) == 0
    assert "24 of 24 trials already done" in capsys.readouterr().out


def test_a_garbled_run_json_is_refused_on_resume(smoke_run, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    (out / "run.json").write_text('{"config": {"task"')
    err = refused(["run", "--config", str(SMOKE), "--out", str(out), "--resume"], capsys)
    assert "run.json cannot be read" in err and "delete it" in err


def test_a_second_run_on_a_folder_in_use_is_refused(tmp_path):
    out = tmp_path / "out"
    args = ["--config", "paper", "--limit", "400", "--out", str(out), "--workers", "1"]
    first = subprocess.Popen(
        bench_command(*args), cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 300
        while data_lines(out / "rows.csv") < 2:
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)

        second = bench(*args, "--resume", timeout=120)

        assert second.returncode == 2
        assert f"being written by another run (process {first.pid})" in second.stderr
        assert "Traceback" not in second.stderr
        assert first.poll() is None  # the first run goes on
    finally:
        first.kill()
        first.wait(timeout=60)


def _children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            found += [int(child) for child in (task / "children").read_text().split()]
        except FileNotFoundError:  # a thread that ended meanwhile
            continue
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def _default_ctrl_c() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _started_with_workers(out: Path, *args: str) -> tuple[subprocess.Popen, list[int]]:
    """A paper run on 2 workers that has written rows; its process and its children."""
    process = subprocess.Popen(
        bench_command("--config", "paper", "--limit", "400", "--out", str(out), *args),
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # As from a terminal: a shell without job control starts `make test &` with Ctrl-C
        # ignored, which its children would inherit.
        preexec_fn=_default_ctrl_c,
    )
    deadline = time.monotonic() + 300
    while data_lines(out / "rows.csv") < 4:
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    return process, _children(process.pid)


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize("executor", ["process", "dask"])
def test_no_worker_outlives_a_killed_run(executor, tmp_path):
    args = ("--workers", "2", "--executor", executor)
    process, children = _started_with_workers(tmp_path / "out", *args)
    children += [grandchild for child in children for grandchild in _children(child)]
    assert len(children) >= 3  # two workers, and a resource tracker or a nanny's helpers

    os.kill(process.pid, signal.SIGKILL)  # the main process only, as an OOM killer would
    process.wait(timeout=60)

    deadline = time.monotonic() + 20
    while any(_alive(child) for child in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    survivors = [child for child in children if _alive(child)]
    for child in survivors:
        os.kill(child, signal.SIGKILL)
    assert not survivors


@pytest.fixture
def ctrl_c_raises():
    """Ctrl-C raising KeyboardInterrupt in this process, as in a terminal, whatever it
    inherited."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


class _InterruptedWhileShuttingDown(ThreadPoolExecutor):
    """An executor that receives Ctrl-C while it shuts down (as when a round ends)."""

    def shutdown(self, wait=True, **kwargs):
        super().shutdown(wait=wait, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)


def test_a_ctrl_c_while_a_round_shuts_down_is_delivered_not_lost(ctrl_c_raises):
    recorded = []

    with pytest.raises(KeyboardInterrupt):
        _round(
            _InterruptedWhileShuttingDown(2), [2, 1], 2, lambda t: [t], lambda e: False,
            recorded.append,
        )  # fmt: skip

    assert sorted(recorded) == [[1], [2]]  # the states in flight finished first


@pytest.mark.parametrize(("sent", "status", "word"), [
    (signal.SIGINT, 130, "interrupted"),
    (signal.SIGTERM, 143, "terminated"),
])  # fmt: skip
def test_an_interrupted_run_says_how_far_it_got_and_resumes(sent, status, word, tmp_path):
    out = tmp_path / "out"
    process, _ = _started_with_workers(out, "--workers", "2")
    if sent == signal.SIGINT:
        os.killpg(process.pid, sent)  # Ctrl-C reaches the whole process group
    else:
        os.kill(process.pid, sent)
    _, err = process.communicate(timeout=120)

    assert process.returncode == status
    assert "Traceback" not in err
    info = json.loads((out / "run.json").read_text())
    assert "finished" not in info and info["interrupted"]
    done = info["trials_done"]
    assert f"{word} after {done} of 400 trials; rerun with --resume to go on" in err
    states = {int(row["trial_id"]) for row in csv.DictReader((out / "rows.csv").open())}
    assert done >= 1 and done <= len(states)


def test_states_whose_worker_died_are_run_again_on_resume(smoke_run, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    header, rows = read_csv(out / "rows.csv")
    killed = rows[0]["trial_id"]
    identity = {"trial_id", "task", "method", "config_id", *STATE_COLUMNS, *SETTING_COLUMNS}
    for row in rows:
        if row["trial_id"] == killed:  # as after its worker was killed from outside, twice
            row.update({c: "" for c in header if c not in identity})
            row.update(status="worker_died", error="the worker process died running this state")
    with (out / "rows.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)

    assert main(["run", "--config", str(SMOKE), "--out", str(out), "--resume"]) == 0

    assert "23 of 24 trials already done, running the other 1" in capsys.readouterr().out
    after, before = read_csv(out / "trials.csv")[1], read_csv(smoke_run[0] / "trials.csv")[1]
    assert [without_timing(row) for row in after] == [without_timing(row) for row in before]


def test_rows_of_an_older_row_format_are_not_resumed_into(smoke_run, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    header, rows = read_csv(out / "rows.csv")
    older = [c for c in header if c not in SETTING_COLUMNS]
    with (out / "rows.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=older, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    before = (out / "rows.csv").read_bytes()

    err = refused(["run", "--config", str(SMOKE), "--out", str(out), "--resume"], capsys)

    assert "holds rows of another row format" in err
    assert (out / "rows.csv").read_bytes() == before


def test_a_dry_run_waits_for_no_one_but_is_refused_while_a_run_holds_the_folder(tmp_path, capsys):
    from tsmrpm_bench import run_folder

    out = tmp_path / "out"
    with run_folder.hold(out):
        err = refused(["run", "--config", "smoke", "--out", str(out), "--dry-run"], capsys)
    assert "being written by another run" in err
    assert not (out / "states.csv").exists()


def test_a_run_json_of_another_trials_subset_resumes_as_the_rows_do(smoke_run, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    subset = toml(tmp_path, "[run]\ntrials = [11, 234]\n")  # the smoke config but its subset

    assert main(["run", "--config", subset, "--out", str(out), "--resume"]) == 0
    assert "2 of 2 trials already done" in capsys.readouterr().out


def test_a_bug_keeps_its_traceback_and_says_it_is_a_bug(monkeypatch, capsys):
    # A ValueError the harness did not raise on purpose (here: from inside a report) is no
    # user's mistake: it is not turned into a one-line "error".
    import tsmrpm_bench.report as report

    def broken(out, partial=False):
        raise ValueError("an internal inconsistency")

    monkeypatch.setattr(report, "write_report", broken)
    code = main(["report", "."])

    err = capsys.readouterr().err
    assert code == 1
    assert "Traceback" in err and "ValueError: an internal inconsistency" in err
    assert "this is a bug in tsmrpm-bench" in err
