import pytest

from tests.benchmark.runs import SMOKE, bench


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """configs/smoke.toml through the CLI with 2 workers: the finished output folder (shared
    by the sweep and report tests; copy it before changing it)."""
    out = tmp_path_factory.mktemp("smoke") / "out"
    result = bench("--config", str(SMOKE), "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stderr
    return out, result
