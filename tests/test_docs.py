"""The README stays the front door, its links resolve, and the site builds without a warning."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

import tsmrpm

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_LINES = 300

FENCE = re.compile(r"^(```|~~~).*?^\1", flags=re.DOTALL | re.MULTILINE)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", flags=re.MULTILINE)
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", flags=re.DOTALL)


def prose(markdown: str) -> str:
    """The text outside fenced code blocks, where links and headings are."""
    return FENCE.sub("", markdown)


def anchor(heading: str) -> str:
    """The anchor GitHub (and mkdocs' toc) gives a heading: lower case, punctuation dropped."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    return {anchor(heading) for heading in HEADING.findall(prose(path.read_text()))}


def relative_links(path: Path) -> list[str]:
    targets = LINK.findall(prose(path.read_text()))
    return [target for target in targets if not re.match(r"[a-z][a-z0-9+.-]*:", target)]


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, (
        f"README.md has {len(lines)} lines, at most {MAX_README_LINES}: move the rest to docs/"
    )


def test_readme_links_resolve():
    links = relative_links(README)
    assert links, "README.md links into docs/"
    broken = []
    for link in links:
        target, _, fragment = link.partition("#")
        path = (README.parent / target).resolve() if target else README
        if not path.exists():
            broken.append(f"{link}: no file {path.relative_to(ROOT)}")
        elif fragment and path.suffix == ".md" and fragment not in anchors(path):
            broken.append(f"{link}: no heading with anchor #{fragment}")
    assert not broken, "README.md has broken links:\n" + "\n".join(broken)


def test_site_builds_strictly(tmp_path):
    """`mkdocs build --strict` fails on any warning: a broken link or anchor, a page left out
    of the nav, a docstring mkdocstrings cannot read. Every public name of `tsmrpm` renders."""
    site = tmp_path / "site"
    command = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)]
    command += ["--config-file", str(ROOT / "mkdocs.yml")]
    build = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    api = (site / "api" / "tsmrpm.html").read_text()
    rendered = set(re.findall(r'id="tsmrpm(?:\.\w+)*\.(\w+)"', api))
    missing = sorted(set(tsmrpm.__all__) - {"__version__"} - rendered)
    assert not missing, f"the API reference lacks {missing}"
    # Docstrings are Markdown: no reStructuredText role is left raw on a page.
    for page in sorted(site.rglob("*.html")):
        roles = re.findall(r":(?:class|func|meth|mod|attr|data|exc):", page.read_text())
        assert not roles, f"{page.relative_to(site)} shows {len(roles)} raw roles"
    # Every link between pages names a file, so the site opened from disk follows it.
    index = (site / "index.html").read_text()
    internal = [
        h for h in re.findall(r'href="([^"#:]+)"', index) if not h.endswith((".css", ".js"))
    ]
    assert internal and all(
        h.endswith((".html", ".png", ".gif", ".svg", ".ico")) for h in internal
    ), internal


DOC_EXAMPLES = [
    (page, index, code)
    for page in sorted(DOCS.rglob("*.md"))
    for index, code in enumerate(PYTHON_BLOCK.findall(page.read_text()))
]


@pytest.mark.parametrize(
    "page, index, code",
    DOC_EXAMPLES,
    ids=[f"{page.relative_to(DOCS)}-{index}" for page, index, _ in DOC_EXAMPLES],
)
def test_docs_example_runs(page, index, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    name = f"{page.relative_to(ROOT)} example {index}"
    exec(compile(code, name, "exec"), {"__name__": "__docs__"})


EXTENDING = DOCS / "extending.md"


@pytest.mark.parametrize(
    "kind",
    [
        "tsmrpm_bench.methods:Method",
        "tsmrpm_bench.tasks:Task",
        "tsmrpm_bench.records:ObservationModel",
        "tsmrpm_bench.engines:Engine",
    ],
)
def test_extending_shows_every_hook_of_each_plug_in_kind(kind):
    import importlib
    import inspect

    module, name = kind.split(":")
    protocol = getattr(importlib.import_module(module), name)
    text = EXTENDING.read_text()
    hooks = {hook for hook in dir(protocol) if not hook.startswith("_")}
    hooks |= set(getattr(protocol, "__annotations__", {})) - {"__dataclass_fields__"}
    missing = sorted(hook for hook in hooks if f" {hook}" not in text and f"`{hook}" not in text)
    assert not missing, f"docs/extending.md does not show the {name} hooks {missing}"
    for hook in ("registration", "plan") if name == "Method" else ():
        parameters = list(inspect.signature(getattr(protocol, hook)).parameters)[1:]
        assert f"{hook}({', '.join(['self', *parameters])})" in text, hook
