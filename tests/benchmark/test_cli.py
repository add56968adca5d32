import json
import subprocess
import sys

import pandas as pd
import pytest
from tsmrpm_bench.cli import main


def test_console_script_prints_help():
    result = subprocess.run(
        [sys.executable, "-m", "tsmrpm_bench.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "registration-quality" in result.stdout


def test_registration_quality_writes_rows_and_a_summary(tmp_path, capsys):
    code = main(
        ["registration-quality", "--every", "3000", "--workers", "1", "--out", str(tmp_path)]
    )

    assert code == 0
    rows = pd.read_csv(tmp_path / "registrations.csv")
    assert len(rows) == 2 * 3  # trial ids 0, 3000, 6000 for both variants
    assert set(rows["variant"]) == {"default", "root-anchored"}
    summary = pd.read_csv(tmp_path / "summary.csv", index_col=0)
    assert "theta_c=45" in summary.columns
    assert "good" in capsys.readouterr().out


def test_bad_every_is_refused(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["registration-quality", "--every", "0"])

    assert exit.value.code == 2
    assert "--every" in capsys.readouterr().err


def test_perf_prints_its_table_and_writes_perf_json(capsys, tmp_path):
    assert main(["perf", "--out", str(tmp_path), "--trials", "1"]) == 0

    out = capsys.readouterr().out
    figures = json.loads((tmp_path / "perf.json").read_text())
    assert {"registration", "many", "first_call", "simulation"} <= set(figures)
    assert "baseline" in out and "wrote" in out


def test_help_shows_defaults_and_the_sampling_of_every(capsys):
    with pytest.raises(SystemExit):
        main(["reachability", "--help"])
    out = capsys.readouterr().out
    assert "(default: tsm-rpm)" in out and "multiple of N" in out and "--config" in out


def test_show_gui_without_a_display_says_why(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["show", "--config", "smoke", "--trial", "11", "--gui"]) == 2
    err = capsys.readouterr().err
    assert "needs a display" in err and "DISPLAY" in err and "--gif" in err


def test_the_pybullet_banner_stays_off_stdout():
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "tsmrpm_bench.cli", "compare", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0 and "pybullet build time" not in result.stdout


def test_run_help_states_each_default_once_and_never_none(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "(default: None)" not in out and "(default: False)" not in out
    assert "(default: paper)" in out and "(default: results/NAME" in out
    executor = out.split("--executor")[2].split("--scheduler")[0]
    assert executor.count("default") == 1, executor


def test_a_run_without_out_goes_to_results_and_the_config_s_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "mine.toml"
    mine.write_text('[run]\ntask = "straighten"\nmethods = ["tps-rpm"]\ntrials = [3, 4]\n')

    assert main(["run", "--config", "smoke", "--dry-run"]) == 0
    assert main(["run", "--config", str(mine), "--dry-run"]) == 0

    assert (tmp_path / "results" / "smoke" / "states.csv").exists()
    assert (tmp_path / "results" / "mine" / "states.csv").exists()
    assert not (tmp_path / "results" / "paper").exists()


def test_a_folder_holds_one_config_s_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--config", "wind", "--limit", "3", "--out", str(out), "--dry-run"]) == 0
    assert (out / "states.csv").exists()

    # A run of another config into the folder: the dry run's listing does not stay beside it.
    assert (
        main(["run", "--config", "paper", "--limit", "1", "--out", str(out), "--workers", "1"]) == 0
    )
    assert not (out / "states.csv").exists() and (out / "trials.csv").exists()

    # A dry run of another config into a folder holding a run is refused; of this one, not.
    assert main(["run", "--config", "wind", "--out", str(out), "--dry-run"]) == 2
    assert "another config" in capsys.readouterr().err
    assert not (out / "states.csv").exists()
    assert main(["run", "--config", "paper", "--limit", "1", "--out", str(out), "--dry-run"]) == 0
    assert (out / "states.csv").exists()
    # A resumed run of the same trials keeps that listing: it is this run's.
    assert main(["run", "--config", "paper", "--limit", "1", "--out", str(out), "--resume"]) == 0
    assert (out / "states.csv").exists()


def test_a_sweep_s_dry_run_counts_trials_states_settings_and_rows(tmp_path, capsys):
    assert main(["run", "--config", "camera", "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "1920 trials (320 states x 6 settings) x 4 methods = 7680 rows" in out


def test_the_eta_leaves_out_the_start_up_and_follows_the_recent_rate():
    import io

    from tsmrpm_bench.cli import _Progress

    now = [0.0]
    stream = io.StringIO()
    progress = _Progress(stream, clock=lambda: now[0], window_s=300.0)
    now[0] = 80.0  # the demonstration, the workers, a first compile
    progress(1, 1801)
    assert "ETA --:--" in stream.getvalue()  # one trial is no rate
    for done in range(2, 102):  # then one trial a second
        now[0] += 1.0
        progress(done, 1801)
    line = stream.getvalue().splitlines()[-1]  # a line every 30 s off a terminal
    assert line == "91/1801 trials  1.00/s  ETA 0:28:30"  # 1710 s to go, not 1710 x 1.8
    for done in range(102, 702):  # the machine slows to one trial in 2 s
        now[0] += 2.0
        progress(done, 1801)
    assert "0.50/s" in stream.getvalue().splitlines()[-1]


def test_a_first_compile_of_the_registration_is_announced_and_a_cached_one_is_not(tmp_path):
    compile_it = [
        sys.executable,
        "-c",
        "from tsmrpm_bench.cli import _compile_registration as c; c()",
    ]
    environment = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    first = subprocess.run(compile_it, env=environment, capture_output=True, text=True, timeout=600)
    again = subprocess.run(compile_it, env=environment, capture_output=True, text=True, timeout=600)

    assert first.returncode == 0 and again.returncode == 0, first.stderr + again.stderr
    assert "compiling the registration (once on this machine" in first.stderr
    assert "compiling" not in again.stderr
