"""The README's Python examples run as written."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
EXAMPLES = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)


def test_readme_has_examples():
    assert EXAMPLES


@pytest.mark.parametrize("index", range(len(EXAMPLES)))
def test_readme_example_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(EXAMPLES[index], f"README.md example {index}", "exec"), {"__name__": "__readme__"})


def test_readme_shows_the_method_protocol_s_signatures():
    import inspect

    from tsmrpm_bench.methods import Method

    text = " ".join(README.read_text().split())
    for hook in ("registration", "plan"):
        parameters = list(inspect.signature(getattr(Method, hook)).parameters)[1:]  # no self
        assert f"`{hook}({', '.join(parameters)})" in text, hook
    members = {name for name in dir(Method) if not name.startswith("_")}
    assert all(f"`{name}`" in text or f"`{name}(" in text for name in members), members


def test_readme_names_every_hook_of_the_task_protocol():
    from tsmrpm_bench.tasks import Task

    text = README.read_text()
    hooks = {name for name in dir(Task) if not name.startswith("_")}
    assert all(f"`{hook}`" in text for hook in hooks), sorted(hooks)
