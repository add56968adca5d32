"""Old run folders read in the current row format, and compare says what changed."""

import csv
import json
import shutil

from tsmrpm_bench.cli import main
from tsmrpm_bench.run_folder import read_rows, trials_frame

OLD_RENAMES = {"distortion_m2": "distortion"}


def write_old_format(new_folder, old_folder):
    """The rows of `new_folder` as the format before booleans and units wrote them."""
    old_folder.mkdir()
    columns, rows = read_rows(new_folder)
    old_columns = [OLD_RENAMES.get(c, c) for c in columns if c != "paper_distortion_m2"]
    with (old_folder / "trials.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=old_columns)
        writer.writeheader()
        for row in rows:
            old = {OLD_RENAMES.get(k, k): v for k, v in row.items() if k != "paper_distortion_m2"}
            for column in ("overstretched", "severed"):
                old[column] = {"True": "1", "False": "0"}.get(old[column], old[column])
            old["severed_frame"] = old["severed_frame"] or "-1"
            writer.writerow(old)


def test_an_old_folder_reads_as_the_current_format(smoke_run, tmp_path):
    write_old_format(smoke_run[0], tmp_path / "old")
    old, new = trials_frame(tmp_path / "old"), trials_frame(smoke_run[0])
    assert old["overstretched"].dtype == "boolean" and old["severed_frame"].dtype == "Int64"
    assert (old["overstretched"] == new["overstretched"]).all()
    assert old["severed_frame"].isna().equals(~new["severed"].astype(bool))
    assert old["distortion_m2"].tolist() == new["distortion_m2"].tolist()
    assert "paper_distortion_m2" not in old


def test_compare_an_old_folder_with_a_new_one_is_identical_but_for_added_columns(
    smoke_run, tmp_path, capsys
):
    write_old_format(smoke_run[0], tmp_path / "old")

    assert main(["compare", str(tmp_path / "old"), str(smoke_run[0])]) == 0

    out = capsys.readouterr().out
    assert "rows identical apart from the timing columns" in out
    assert "columns added in B (not compared): paper_distortion_m2" in out


def test_report_on_an_unfinished_run_gives_the_resume_command(smoke_run, tmp_path, capsys):
    import json

    out = tmp_path / "out"
    shutil.copytree(smoke_run[0], out)
    (out / "trials.csv").unlink()
    info = json.loads((out / "run.json").read_text())
    del info["finished"]
    (out / "run.json").write_text(json.dumps(info))

    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unfinished run (24 of 24 states done" in err
    # The run's own command line (run.json's), writing into the folder where it is now.
    resume = next(line.strip() for line in err.splitlines() if line.startswith("  tsmrpm"))
    assert resume.startswith("tsmrpm-bench run --config ") and "smoke.toml" in resume
    assert f"--out {out}" in resume and resume.endswith("--resume")
    assert not (out / "table1.md").exists() and not list(out.glob(".report-*"))

    assert main(["report", "--partial", str(out)]) == 0
    assert "PARTIAL" in (out / "table1.md").read_text()
    assert (out / "report.md").read_text().startswith("# Benchmark report (partial)")


def test_compare_tests_the_distributions_of_the_continuous_figures(smoke_run, tmp_path):
    from tsmrpm_bench.compare import compare_runs

    columns, rows = read_rows(smoke_run[0])
    (tmp_path / "moved").mkdir()
    with (tmp_path / "moved" / "trials.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            if row["distortion_m2"]:  # every distortion larger than any of the run's
                row["distortion_m2"] = repr(float(row["distortion_m2"]) + 1.0)
            writer.writerow(row)

    same = compare_runs(smoke_run[0], smoke_run[0]).figures
    moved = compare_runs(smoke_run[0], tmp_path / "moved").figures

    for method in same:
        assert same[method]["distortion (1e-5 m²)"].ks_pvalue == 1.0
        assert moved[method]["distortion (1e-5 m²)"].ks_pvalue < 1e-3
        assert moved[method]["paper's measure (1e-5 m²)"].ks_pvalue == 1.0
        assert moved[method]["overstretched (%)"].ks_pvalue is None  # a rate: paired only


def test_compare_says_when_the_runs_were_compiled_for_different_cpus(smoke_run, tmp_path, capsys):
    other = tmp_path / "other"
    shutil.copytree(smoke_run[0], other)
    info = json.loads((other / "run.json").read_text())
    cpu = info["machine"]["cpu"]
    info["machine"]["cpu"] = "another-cpu"
    (other / "run.json").write_text(json.dumps(info))

    assert main(["compare", str(smoke_run[0]), str(smoke_run[0])]) == 0
    assert "different CPUs" not in capsys.readouterr().out
    assert main(["compare", str(smoke_run[0]), str(other)]) == 0
    assert f"compiled for different CPUs ({cpu} in A, another-cpu in B)" in capsys.readouterr().out
    # A trials.csv named alone is read beside its run.json.
    assert main(["compare", str(smoke_run[0] / "trials.csv"), str(other / "trials.csv")]) == 0
    assert "different CPUs" in capsys.readouterr().out


def test_compare_of_small_runs_prints_no_scipy_warning(smoke_run, tmp_path):
    # Five trials a hair apart: SciPy's exact KS computation fails there and warns.
    import warnings

    from tsmrpm_bench.compare import compare_runs

    columns, rows = read_rows(smoke_run[0])
    trials = sorted({row["trial_id"] for row in rows})[:5]
    for name, scale in (("a", 1.0), ("b", 1.0 + 1e-9)):
        (tmp_path / name).mkdir()
        with (tmp_path / name / "trials.csv").open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=columns)
            writer.writeheader()
            for row in rows:
                if row["trial_id"] in trials:
                    if row["distortion_m2"]:
                        row["distortion_m2"] = repr(scale * float(row["distortion_m2"]))
                    writer.writerow(row)

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        figures = compare_runs(tmp_path / "a", tmp_path / "b").figures

    for method in figures:
        assert 0.0 < figures[method]["distortion (1e-5 m²)"].ks_pvalue <= 1.0
