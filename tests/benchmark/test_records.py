"""The records layer: the parts that read and write plain records import no PyBullet, nor does
the trial path, which opens its scene through the engine seam."""

import subprocess
import sys

import pytest

PLAIN = ["config", "methods", "tasks", "records", "report", "compare", "run_folder", "grid",
         "trial", "engines", "sim.execute", "paper"]  # fmt: skip


@pytest.mark.parametrize("module", PLAIN)
def test_a_records_module_imports_no_pybullet(module):
    code = (
        f"import sys, tsmrpm_bench.{module}; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pybullet'))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)

    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_the_pybullet_scene_does_import_it():
    code = "import sys, tsmrpm_bench.sim.scene; print('pybullet' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)

    assert result.stdout.strip() == "True"
