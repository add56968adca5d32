"""The distribution as a user installs it: the library alone needs numpy, scipy and numba,
nothing generic lands at the top of site-packages, and the CLI works from any directory."""

import subprocess
import sys
import sysconfig
import zipfile
from email.parser import Parser
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel_build(tmp_path_factory) -> tuple[Path, str]:
    """The wheel, built once for the module with the environment's pinned setuptools, and
    what the build printed."""
    folder = tmp_path_factory.mktemp("wheel")
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",  # with the environment's pinned setuptools
            "--quiet",
            "-w",
            str(folder),
            str(REPO),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert built.returncode == 0, built.stderr
    (path,) = folder.glob("tsmrpm-*.whl")
    return path, built.stdout + built.stderr


@pytest.fixture(scope="module")
def wheel(wheel_build) -> Path:
    return wheel_build[0]


def test_the_wheel_builds_without_a_warning(wheel_build):
    assert "Warning" not in wheel_build[1]


def test_the_environment_is_the_pinned_set():
    """`make install` installs exactly constraints.txt's versions: every distribution in this
    environment is pinned there, at the version installed."""
    pins = dict(
        line.split("==")
        for line in (REPO / "constraints.txt").read_text().splitlines()
        if line and not line.startswith("#")
    )
    canonical = {name.lower().replace("_", "-"): version for name, version in pins.items()}
    installed = {
        d.metadata["Name"].lower().replace("_", "-"): d.version
        for d in metadata.distributions()
        if d.metadata["Name"] != "tsmrpm"
    }
    unpinned = sorted(set(installed) - set(canonical))
    moved = sorted(
        f"{n} {installed[n]} (pinned {canonical[n]})"
        for n in installed
        if n in canonical and installed[n] != canonical[n]
    )
    assert not unpinned and not moved, f"unpinned: {unpinned}; other versions: {moved}"


def test_the_wheel_installs_only_the_project_s_own_top_level_names(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
        requires = Parser().parsestr(archive.read(metadata).decode()).get_all("Requires-Dist")
    top = {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")}

    assert top == {"tsmrpm", "tsmrpm_bench"}
    assert "tsmrpm_bench/configs/paper.toml" in names
    assert "tsmrpm_bench/assets/lrmate200id7l/lrmate200id7l.urdf" in names
    plain = sorted(r.split(">")[0] for r in requires if "extra ==" not in r)
    assert plain == ["numba", "numpy", "scipy"]
    bench = [r for r in requires if 'extra == "bench"' in r]
    assert any(r.startswith("pybullet") for r in bench)


@pytest.fixture(scope="module")
def bare_python(wheel, tmp_path_factory) -> Path:
    """The Python of a fresh environment holding the wheel without its extras: numpy, scipy
    and numba (linked from this environment), nothing else (no pybullet, ...)."""
    environment = tmp_path_factory.mktemp("bare") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(environment)], check=True, timeout=300)
    python = environment / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
        check=True,
        timeout=300,
    )
    site = Path(sysconfig.get_paths()["purelib"])
    target = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    for entry in site.iterdir():
        if entry.name.split(".")[0].split("-")[0] in ("numpy", "scipy", "numba", "llvmlite"):
            (target / entry.name).symlink_to(entry)
    return python


def test_the_library_alone_imports_and_registers_in_a_fresh_environment(bare_python, tmp_path):
    python = bare_python
    check = (
        "import importlib.util, sys\n"
        "import numpy as np, tsmrpm\n"
        "line = np.linspace(0, 1, 11)\n"
        "rope = np.column_stack([line, 0.1 * line ** 2])\n"
        "config = tsmrpm.RPMConfig(backend='numpy')  # the reference: no compiling here\n"
        "registration = tsmrpm.tps_rpm(rope, rope + [0.05, 0.02], config)\n"
        "assert registration.correspondence.argmax(axis=1).tolist() == list(range(11))\n"
        "for name in ('pybullet', 'pandas', 'matplotlib', 'sim', 'benchmark', 'assets'):\n"
        "    assert importlib.util.find_spec(name) is None, name\n"
        "print(tsmrpm.__version__)\n"
    )
    result = subprocess.run(
        [str(python), "-I", "-c", check], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )

    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == __import__("tsmrpm").__version__


@pytest.mark.parametrize(
    "command",
    [
        ["run", "--limit", "1"],  # a dry run needs no simulator: it lists the trials
        ["report", "results/paper"],
        ["show", "--trial", "11", "--png", "strip.png"],
        ["reachability"],
        ["perf"],
    ],
)
def test_a_command_without_its_extra_says_which_to_install(bare_python, tmp_path, command):
    script = bare_python.parent / "tsmrpm-bench"

    result = subprocess.run(
        [str(script), *command], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )

    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"tsmrpm-bench: error: {command[0]} needs the bench extra")
    assert "pip install 'tsmrpm[bench]'" in lines[0]


def test_the_cli_runs_a_shipped_config_by_name_from_another_directory(tmp_path):
    command = Path(sys.executable).parent / "tsmrpm-bench"

    result = subprocess.run(
        [str(command), "run", "--config", "paper", "--limit", "1", "--out", "out"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )

    assert result.returncode == 0, result.stderr
    assert "2 rows (ok 2)" in result.stdout
    assert (tmp_path / "out" / "trials.csv").exists()
    version = subprocess.run([str(command), "--version"], capture_output=True, text=True)
    assert version.stdout.strip() == f"tsmrpm-bench {__import__('tsmrpm').__version__}"


def test_the_version_citation_and_licence_agree():
    import tomllib

    import tsmrpm

    citation = (REPO / "CITATION.cff").read_text()
    assert f"\nversion: {tsmrpm.__version__}\n" in citation
    assert "Tangent Space Mapping and Non-Rigid Registration" in citation
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["dynamic"] == ["version"]


@pytest.mark.parametrize(
    "target, extras",
    [("bench", "'.[bench]'"), ("test", "'.[bench,dask,gym,mujoco,test,docs,dev]'")],
)
def test_make_installs_the_pinned_set_with_the_extras_its_job_needs(target, extras):
    plan = subprocess.run(
        ["make", "--dry-run", "--always-make", target],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    installs = [line for line in plan.splitlines() if "pip install" in line]

    assert installs and all("--constraint constraints.txt" in line for line in installs)
    assert [line for line in installs if " -e " in line][0].count(extras) == 1
    assert all("--upgrade" not in line for line in installs)
