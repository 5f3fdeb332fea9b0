"""The README's and the docs pages' Python examples run as written; the README keeps its size and
its quick-start commands; every public name has its place on one page of the API reference."""

import inspect
import pathlib
import re
import textwrap
import types

import pytest

import trackride_jax as tr

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
# architecture.md's worked example registers an output for the whole process (tests/test_extensions.py
# runs the same extension points with a throwaway output); every other page's examples run here
RUN = [p for p in PAGES[1:] if p.name != "architecture.md"]
API_PAGES = sorted((ROOT / "docs" / "api").glob("*.rst"))


def _python_blocks(path):
    text = path.read_text()
    if path.suffix == ".rst":  # a ``.. code-block:: python`` directive and its indented body
        blocks = re.findall(r"^\.\. code-block:: python\n\n((?:(?:   .*)?\n)+)", text, flags=re.M)
        return [textwrap.dedent(b) for b in blocks]
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def _run_page(path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the examples read files of examples/ by relative paths
    namespace = {}  # the blocks of one page run in order, in one namespace
    for block in _python_blocks(path):
        exec(compile(block, str(path.relative_to(ROOT)), "exec"), namespace)


def test_readme_python_example_runs(capsys, monkeypatch):
    assert _python_blocks(README), "README has no python example"
    _run_page(README, monkeypatch)
    assert "Hz" not in capsys.readouterr().err


@pytest.mark.parametrize("path", RUN + API_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_docs_python_examples_run(path, monkeypatch):
    _run_page(path, monkeypatch)


def test_readme_is_short_and_keeps_the_quick_start_commands():
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    for command in ('pip install -e . && trackride reproduce --out paper_study',
                    'pip install -e ".[test]" && python -m pytest -q'):
        assert f"```bash\n{command}\n```" in text


def test_docs_links_resolve():
    bad = []
    for page in [*PAGES, ROOT / "examples" / "README.md"]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" not in target and not (page.parent / target).exists():
                bad.append((page.name, target))
    assert not bad, bad


def test_every_public_name_is_on_one_api_page():
    public = {n for n in dir(tr) if not n.startswith("_") and not isinstance(getattr(tr, n), types.ModuleType)}
    seen = []
    for page in API_PAGES:
        seen += re.findall(r"^\.\. (?:auto(?:class|function)|py:data):: (\w+)", page.read_text(), flags=re.M)
    assert sorted(public - set(seen)) == [] and len(seen) == len(set(seen))
    assert all(inspect.getmodule(getattr(tr, n)) is not None for n in seen if callable(getattr(tr, n)))
