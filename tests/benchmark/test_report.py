"""`tsmrpm-bench report` and `show` on the smoke run's output (real files, real replays)."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from tsmrpm_bench.cli import main
from tsmrpm_bench.paper.table import PAPER_TABLE

from tests.benchmark.runs import SMOKE

FIGURES = (
    "by_parameter.png",
    "distributions.png",
    "gripper_distance.png",
    "trial.png",
    "tangent_graphs.png",
    "final_shapes.png",
)


@pytest.fixture(scope="module")
def report(smoke_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "out"
    shutil.copytree(smoke_run[0], out)
    assert main(["report", str(out)]) == 0
    return out


def assert_real_png(path):
    with Image.open(path) as image:
        assert image.format == "PNG"
        pixels = np.asarray(image.convert("RGB"))
    assert min(pixels.shape[:2]) >= 200
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50  # a picture, not a blank


def test_report_writes_every_file(report):
    for name in ("table1.md", "table1.csv", "report.md"):
        assert (report / name).stat().st_size > 0
    for name in FIGURES:
        assert_real_png(report / "figures" / name)
    text = (report / "report.md").read_text()
    for name in FIGURES:
        assert f"figures/{name}" in text
    assert "TSM-RPM (tsm-rpm): 0 of 24 trials overstretched" in text
    assert (report / "README.md").read_text().count("`paper_distortion_m2`") >= 1
    assert not list(report.glob(".report-*"))  # the scratch folder is gone


def test_report_carries_its_provenance(report):
    import json

    info = json.loads((report / "run.json").read_text())
    table = pd.read_csv(report / "table1.csv")
    assert (table["run_commit"] == info["git_commit"]).all()
    assert (table["config"] == "smoke").all() and (table["states"] == 24).all()
    for name in ("table1.md", "report.md"):
        text = (report / name).read_text()
        assert info["git_commit"][:10] in text and "config smoke" in text
        assert info["first_started"] in text and "2 workers" in text


def test_table1_gives_rates_with_wilson_intervals_and_says_it_is_a_subset(report):
    markdown = (report / "table1.md").read_text()
    assert "54.0% [52.8, 55.1] (3968/7350)" in markdown  # the paper's TPS-RPM row
    assert "0.0% [0.0, 13.8] (0/24)" in markdown  # TSM-RPM never overstretches
    assert "| TPS-RPM | this run | 24 of 7350 |" in markdown
    assert "subset (24 of 7350" in markdown and "one standard deviation" in markdown
    assert "1e-5 m²" in markdown and "paper's measure" in markdown


def test_wilson_interval_matches_its_closed_form():
    from tsmrpm_bench.statistics import wilson_interval

    low, high = wilson_interval(4025, 7350)
    assert (round(100 * low, 1), round(100 * high, 1)) == (53.6, 55.9)
    assert wilson_interval(0, 24)[0] == 0.0 and wilson_interval(24, 24)[1] == 1.0


def test_parameters_table_joins_on_method(report):
    parameters = pd.read_csv(report / "parameters.csv")
    trials = pd.read_csv(report / "trials.csv")
    joined = trials.merge(parameters, on="method", validate="many_to_one")
    assert len(joined) == len(trials) and (joined["noise_std_m"] == 0.0).all()
    assert "noise_std_m" not in parameters  # the rows carry it
    assert "known_length=True" in parameters.set_index("method").loc["tsm-rpm", "method_settings"]


def test_table1_numbers_equal_a_recomputation_from_trials_csv(report):
    trials = pd.read_csv(report / "trials.csv")
    assert trials["overstretched"].dtype == bool and trials["severed"].dtype == bool
    table = pd.read_csv(report / "table1.csv")
    ours = table[table["source"] == "this run"].set_index("method")
    for method, group in trials.groupby("method"):
        row, ok = ours.loc[method], group[group["status"] == "ok"]
        times = 1e3 * group["registration_s"]
        assert row["n"] == len(group)
        assert row["registration_ms_mean"] == pytest.approx(times.mean())
        assert row["registration_ms_std"] == pytest.approx(times.std())
        assert row["registration_ms_median"] == pytest.approx(times.median())
        assert row["registration_ms_q3"] == pytest.approx(times.quantile(0.75))
        for column in ("distortion_m2", "paper_distortion_m2"):
            assert row[f"{column}_mean"] == pytest.approx(ok[column].mean())
            assert row[f"{column}_std"] == pytest.approx(ok[column].std())
        assert row["overstretched"] == group["overstretched"].sum()
        assert row["overstretched_rate"] == pytest.approx(group["overstretched"].mean())
        assert row["severed"] == group["severed"].sum()
        assert row["status_ok"] == row["ok"] == len(ok)
    paper = table[table["source"] == "paper"].set_index("method")
    assert paper.loc["tps-rpm", "overstretched"] == PAPER_TABLE["tps-rpm"]["overstretched"]
    assert paper.loc["tsm-rpm", "n"] == 7350


def test_overstretch_counts_are_plain_integers(report):
    lines = (report / "table1.csv").read_text().splitlines()
    header = lines[0].split(",")
    column = header.index("overstretched")
    assert all(line.split(",")[column].isdigit() for line in lines[1:])
    markdown = (report / "table1.md").read_text()
    assert "(3968/7350)" in markdown and "3968.0" not in markdown


def test_report_on_a_run_with_failed_trials_counts_them(smoke_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    trials = pd.read_csv(out / "trials.csv", dtype={"error": str})
    failed = trials.index[:5]
    trials.loc[failed, "status"] = "sim_error"
    trials.loc[failed, "error"] = "rope state is not finite"
    trials.loc[failed, ["distortion_m2", "registration_s"]] = np.nan
    trials.to_csv(out / "trials.csv", index=False)

    assert main(["report", str(out)]) == 0

    table = pd.read_csv(out / "table1.csv")
    ours = table[table["source"] == "this run"]
    assert ours["status_sim_error"].sum() == 5
    assert (ours["status_ok"] + ours["status_sim_error"]).tolist() == ours["n"].tolist()
    assert "sim_error" in (out / "report.md").read_text()


def test_report_on_a_folder_without_trials_says_so(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "trials.csv" in err and "does not exist" in err and "Traceback" not in err


def test_show_writes_a_gif_and_a_png_and_prints_the_row(smoke_run, tmp_path, capsys):
    gif, png = tmp_path / "trial.gif", tmp_path / "trial.png"
    args = ["show", "--config", str(SMOKE), "--trial", "11", "--method", "tsm-rpm"]
    demos = str(smoke_run[0] / "demos")

    assert main([*args, "--gif", str(gif), "--png", str(png), "--demos", demos]) == 0

    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames > 10
    assert_real_png(png)
    out = capsys.readouterr().out
    trials = pd.read_csv(smoke_run[0] / "trials.csv")
    row = trials[(trials["trial_id"] == 11) & (trials["method"] == "tsm-rpm")].iloc[0]
    assert f"max_gripper_distance_m   {float(row['max_gripper_distance_m'])!r}" in out
    assert f"distortion_m2            {float(row['distortion_m2'])!r}" in out


def test_show_refuses_a_trial_outside_the_grid(capsys):
    assert main(["show", "--config", str(SMOKE), "--trial", "7350"]) == 2
    assert "trial_id" in capsys.readouterr().err


# --- a custom run: noise, drops, a swept registration setting and a plug-in method ------

CUSTOM_STATES = (11, 234, 1111, 2121, 3700, 5555)
CLAMPED = Path(__file__).parent / "plugins" / "clamped_tps.py"


@pytest.fixture(scope="module")
def custom_report(smoke_run, tmp_path_factory):
    """A run of 6 states, noisy observations with drops, lam0 swept over 2 values and a
    plug-in method beside the paper's two, reported."""
    folder = tmp_path_factory.mktemp("custom")
    config = folder / "custom.toml"
    config.write_text(
        f"[run]\ntrials = {list(CUSTOM_STATES)}\n"
        'methods = ["tps-rpm", "tsm-rpm", "tps-rpm-clamped"]\n'
        f'plugins = ["{CLAMPED}"]\n'
        "[observation]\nnoise_std_m = 0.003\ndrop_fraction = 0.1\n"
        "[registration]\nlam0 = [1.0, 0.5]\n"
    )
    out = folder / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")  # the same demonstration settings
    assert main(["run", "--config", str(config), "--out", str(out), "--workers", "2"]) == 0
    assert main(["report", str(out)]) == 0
    return out


def test_a_custom_report_states_every_setting_that_differs_from_the_paper(custom_report):
    for name in ("table1.md", "report.md"):
        text = (custom_report / name).read_text()
        assert "differs from configs/paper.toml in:" in text
        assert "observation.noise_std_m = 0.003 (paper.toml: 0.0)" in text
        assert "observation.drop_fraction = 0.1 (paper.toml: 0.0)" in text
        assert "registration.lam0 swept over [1.0, 0.5] (paper.toml: 1.0)" in text
        assert "run.methods = [tps-rpm, tsm-rpm, tps-rpm-clamped]" in text
        assert f"run.plugins = [{CLAMPED}]" in text
        assert "run.trials = 6 of the 7350 states" in text


def test_a_custom_report_leaves_out_the_paper_rows_and_says_why(custom_report):
    table = pd.read_csv(custom_report / "table1.csv")
    assert set(table["source"]) == {"this run"}
    markdown = (custom_report / "table1.md").read_text()
    assert "(3968/7350)" not in markdown and "| paper |" not in markdown
    assert (
        "The paper's rows are left out: its observations are not the paper's exact rope nodes; "
        "its registration settings are not the paper's." in markdown
    )
    assert "subset" not in markdown


def test_a_custom_report_counts_its_states_and_trials(custom_report):
    table = pd.read_csv(custom_report / "table1.csv")
    assert (table["states"] == 6).all() and (table["settings"] == 2).all()
    assert (table["trials"] == 12).all() and (table["rows"] == 36).all()
    assert (table["n"] == 6).all()  # per method and setting
    assert (table["states_of_grid"] == "6 of 7350").all()
    for name in ("table1.md", "report.md"):
        text = (custom_report / name).read_text()
        assert "6 states under 2 settings: 12 trials, 36 rows" in text


def test_a_custom_report_says_what_its_registration_times_hold(custom_report):
    markdown = (custom_report / "table1.md").read_text()
    assert "differ only by their transfer" not in markdown
    assert "TPS-RPM, TSM-RPM and TPS-RPM (clamped) share one registration per trial" in markdown
    assert "TSM-RPM registers again where noise or dropped points" in markdown
    assert "first listed of the run's swept registration settings" in markdown
    report = (custom_report / "report.md").read_text()
    assert "what differs is more than their transfer" in report
    assert "what differs between" not in report


def test_the_paper_config_keeps_the_paper_rows_and_its_note():
    from tsmrpm_bench.config import parse_config
    from tsmrpm_bench.paper.table import TABLE_NOTE, paper_config
    from tsmrpm_bench.report import run_conditions

    trials = pd.DataFrame({"trial_id": [0, 0], "task": "straighten", "method": list(PAPER_TABLE)})
    paper = run_conditions(paper_config(), trials)
    assert paper.differences == () and paper.reference_left_out == "" and paper.shared_registration
    assert paper.registration_note == (
        "The methods share one registration per state, so their registration times differ "
        "only by their transfer."
    )
    assert TABLE_NOTE.endswith("the measure the paper's row uses.")
    # A subset of the paper's grid keeps the rows; a seed is stated but changes no node.
    subgrid = run_conditions(
        parse_config({"grid": {"l0_m": [0.1, 0.3]}, "run": {"seed": 3}}), trials
    )
    assert subgrid.reference_left_out == ""
    assert "run.seed = 3 (paper.toml: 0)" in subgrid.differences
    assert "grid.l0_m = [0.1, 0.3] (paper.toml: [0.1, 0.14, 0.18, 0.22, 0.26, 0.3])" in (
        subgrid.differences
    )
    anchored = parse_config({"methods": {"tps-rpm": {"anchored": True}}})
    left_out = run_conditions(anchored, trials)
    assert left_out.reference_left_out == (
        "The paper's rows are left out: its TPS-RPM settings are not the paper's."
    )
    assert "methods.tps-rpm.anchored = True (the method's default: False)" in left_out.differences
    outside = run_conditions(parse_config({"grid": {"l0_m": [0.12]}}), trials)
    assert "its grid has states outside the paper's" in outside.reference_left_out


def _drawn_figures(monkeypatch, draw):
    """The matplotlib figures `draw()` saves, kept open to read their legends and titles."""
    from tsmrpm_bench.paper import figures

    kept = []
    monkeypatch.setattr(figures, "save", lambda fig, path, tight=False: kept.append(fig) or path)
    draw(figures)
    return kept


def test_a_sweeps_figures_draw_each_setting_with_its_own_n(custom_report, monkeypatch, tmp_path):
    trials = pd.read_csv(custom_report / "trials.csv")
    by_parameter, distributions, gripper = _drawn_figures(
        monkeypatch, lambda figures: figures.row_figures(trials, 0.4, tmp_path)
    )
    labels = {text.get_text() for text in by_parameter.axes[0].get_legend().get_texts()}
    assert labels == {
        f"{label}, lam0={lam0}"
        for label in ("TPS-RPM", "TSM-RPM", "TPS-RPM (clamped)")
        for lam0 in (1.0, 0.5)
    }
    for ax, column in zip(by_parameter.axes[:5], ("p0_x_m", "p0_y_m", "theta0_deg"), strict=False):
        sizes = trials.groupby(["method", "setting", column]).size()
        low, high = sizes.min(), sizes.max()
        assert ax.get_title().startswith(f"n = {low}" + (f"..{high}" if high != low else ""))
    ecdf = {text.get_text() for text in gripper.axes[0].get_legend().get_texts()}
    assert "TSM-RPM, lam0=0.5 (n = 6)" in ecdf and "TPS-RPM, lam0=1.0 (n = 6)" in ecdf
    histogram = {text.get_text() for text in distributions.axes[3].get_legend().get_texts()}
    assert "TPS-RPM (clamped), lam0=0.5 (n = 6)" in histogram
    assert "One line per method and swept setting" in (custom_report / "report.md").read_text()


def test_the_trial_figure_has_no_wide_empty_margin(custom_report):
    with Image.open(custom_report / "figures" / "trial.png") as image:
        pixels = np.asarray(image.convert("L"))
    blank = (pixels > 250).all(axis=1)  # rows with nothing drawn
    longest, run = 0, 0
    for row in blank:
        run = run + 1 if row else 0
        longest = max(longest, run)
    assert longest < 0.1 * len(pixels)
    columns = (pixels > 250).all(axis=0)
    assert columns[: int(0.05 * len(columns))].sum() < 0.02 * len(columns)


def test_the_report_writes_its_tables_and_row_figures_without_pybullet(smoke_run, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    script = (
        "import sys\n"
        "sys.modules['pybullet'] = None  # as where it is not installed: importing it fails\n"
        "from tsmrpm_bench.cli import main\n"
        f"code = main(['report', {str(out)!r}])\n"
        "assert 'pybullet' not in {m.split('.')[0] for m in sys.modules if sys.modules[m]}\n"
        "raise SystemExit(code)\n"
    )
    report = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)

    assert report.returncode == 0, report.stderr
    figures = {path.name for path in (out / "figures").iterdir()}
    assert figures == {"by_parameter.png", "distributions.png", "gripper_distance.png"}
    assert not figures & {"trial.png", "tangent_graphs.png", "final_shapes.png"}
    text = " ".join((out / "report.md").read_text().split())
    assert (
        "(trial.png, tangent_graphs.png, final_shapes.png) are left out: they need pybullet, "
        "the pybullet engine, which is not installed here" in text
    )
    assert (out / "table1.md").is_file() and (out / "table1.csv").is_file()


def test_the_conditions_name_a_method_s_settings_table_and_its_sweep():
    from tsmrpm_bench.config import parse_config
    from tsmrpm_bench.paper.table import paper_config
    from tsmrpm_bench.report import config_differences

    config = parse_config(
        {
            "run": {"methods": ["tps-rpm", "cpd"]},
            "methods": {"cpd": {"config": {"beta": [2.0, 3.0], "w": 0.1}}},
        }
    )

    texts = config_differences(config, paper_config())
    assert "methods.cpd.config.beta swept over [2.0, 3.0] (the method's default: 2.0)" in texts
    assert "methods.cpd.config = {'beta': 2.0, 'w': 0.1} (the method's default: " in " ".join(texts)
