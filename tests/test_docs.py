"""The documentation: plugin doc blocks in Mitsuba's form, and the Sphinx build.

1. every plugin module's doc block has Mitsuba's parts (a labelled title, the
   ``pluginparameters`` list, an XML and a Python example); the XML parses, the Python
   compiles, and both name a plugin the module registers; 1b: an old ``list-table``
   block without examples is refused (the check's control);
2. (slow) the Python examples that need no file run, each in a fresh interpreter;
3. (slow) the build of ``make docs``: Sphinx with warnings as errors and every
   cross-reference resolved (``-W -n``), the gallery's examples run, then every relative
   link and anchor of the HTML checked (no network); 3b: the link check finds a missing
   page and a missing anchor (its control);
4. the README's relative links name files of the repository, it shows the short path
   (demo, test, a plugin in XML and in Python, compare) in at most 200 lines; 4b: a
   broken link and missing parts are found (the check's control);
5. (slow) the README's XML scene renders with ``mi-envmap render`` and its Python example
   runs.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from mi_envmap.mitsuba.registry import PLUGIN_MODULES, plugin_module

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = ROOT / "mi_envmap" / "plugins"


def doc_block(module: str) -> str:
    path = PLUGINS / f"{module}.py"
    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")), clean=True) or ""


def code_tab(doc: str, language: str) -> str | None:
    """The code of the ``.. code-tab:: LANGUAGE`` block of a doc block (dedented), or None."""
    match = re.search(rf"^( *)\.\. code-tab:: {language}\n((?:\n|\1 {{4}}.*\n?)+)", doc, re.M)
    if not match:
        return None
    indent = len(match.group(1)) + 4
    return "\n".join(line[indent:] for line in match.group(2).splitlines()).strip() + "\n"


def form_problems(doc: str) -> list[str]:
    """What a doc block lacks of Mitsuba's form (empty: nothing)."""
    problems = []
    if not re.match(r"\.\. _plugin-[\w-]+:\n\n.+\(:monosp:`[^`]+`\)\n-{3,}\n", doc):
        problems.append("no '.. _plugin-NAME:' label and 'Title (:monosp:`name`)' title underlined with '-'")
    if not re.search(r"^\.\. pluginparameters::\n\n \* - ", doc, re.M):
        problems.append("no '.. pluginparameters::' list")
    if "list-table" in doc:
        problems.append("a list-table (Mitsuba's form is pluginparameters)")
    for language in ("xml", "python"):
        if code_tab(doc, language) is None:
            problems.append(f"no '.. code-tab:: {language}' example under '.. tabs::'")
    return problems


def example_types(doc: str) -> tuple[set[str], set[str]]:
    """The plugin types the XML and the Python example name (parsed and compiled here)."""
    xml = code_tab(doc, "xml").replace("...", "")
    root = ET.fromstring(f"<examples>{xml}</examples>")
    python = code_tab(doc, "python")
    compile(python, "<python example>", "exec")
    return ({e.get("type") for e in root.iter() if e.get("type")},
            set(re.findall(r"""["']type["']: ["'](\w+)["']""", python)))


@pytest.mark.parametrize("module", PLUGIN_MODULES)
def test_1_every_plugin_doc_block_is_in_mitsubas_form_with_both_examples(module):
    doc = doc_block(module)
    assert form_problems(doc) == []
    own = set(plugin_module(module).mitsuba_plugins())
    xml_types, python_types = example_types(doc)
    assert own & xml_types, f"the XML example of {module} shows none of {sorted(own)}"
    assert own & python_types, f"the Python example of {module} shows none of {sorted(own)}"


def test_1b_an_old_list_table_block_without_examples_is_refused():
    old = ("Analytic environment (:monosp:`analytic_envmap`)\n"
           "================================================\n\n"
           "The ground truth.\n\n.. list-table::\n   :header-rows: 1\n\n   * - Parameter\n     - Type\n\n"
           ".. code-block:: xml\n\n    <emitter type=\"analytic_envmap\"/>\n")
    problems = form_problems(old)
    assert len(problems) == 5, problems


def runnable_examples():
    """The Python examples that read no file (the others name files of a user's scene)."""
    found = [(m, code_tab(doc_block(m), "python")) for m in PLUGIN_MODULES]
    return [pytest.param(code, id=m) for m, code in found if code and '"filename"' not in code]


@pytest.mark.slow
@pytest.mark.parametrize("code", runnable_examples())
def test_2_python_examples_run(code, tmp_path):
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]


class _Links(HTMLParser):
    """The ``<a href>`` targets and the anchors (``id``, ``name``) of one HTML page."""

    def __init__(self):
        super().__init__()
        self.hrefs: list[str] = []
        self.anchors: set[str] = set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for key in ("id", "name"):
            if attrs.get(key) and not (key == "name" and tag == "meta"):
                self.anchors.add(attrs[key])
        if tag == "a" and attrs.get("href"):
            self.hrefs.append(attrs["href"])


def broken_links(html_root: Path) -> list[str]:
    """Every relative link of the pages under ``html_root`` whose page or anchor is missing."""
    pages = {}
    for path in sorted(html_root.rglob("*.html")):
        parser = _Links()
        parser.feed(path.read_text(encoding="utf-8"))
        pages[path.resolve()] = parser
    broken = []
    for page, links in pages.items():
        for href in links.hrefs:
            parts = urlsplit(href)
            if parts.scheme or parts.netloc:
                continue  # external: not checked (no network)
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if not target.exists():
                broken.append(f"{page.relative_to(html_root.resolve())}: {href} (no such file)")
            elif parts.fragment and target in pages and unquote(parts.fragment) not in pages[target].anchors:
                broken.append(f"{page.relative_to(html_root.resolve())}: {href} (no such anchor)")
    return broken


@pytest.mark.slow
def test_3_docs_build_with_warnings_as_errors_and_their_links_resolve(tmp_path):
    pytest.importorskip("sphinx")
    out = tmp_path / "html"
    done = subprocess.run([sys.executable, "-m", "sphinx", "-E", "-b", "html", "-W", "--keep-going", "-n",
                           "-q", "-d", str(tmp_path / "doctrees"), str(ROOT / "docs"), str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-5000:]
    assert (out / "reference" / "plugins.html").is_file() and (out / "auto_examples" / "index.html").is_file()
    assert list((out / "_images").glob("sphx_glr_plot_*_001.png")), "the gallery made no picture"
    assert broken_links(out) == []


def test_3b_the_link_check_finds_a_missing_page_and_a_missing_anchor(tmp_path):
    (tmp_path / "b.html").write_text('<h1 id="there">B</h1>', encoding="utf-8")
    (tmp_path / "a.html").write_text(
        '<a href="b.html#there">ok</a> <a href="#top">ok</a> <p id="top"></p> <a href="https://x.org/y">ext</a>'
        '<a href="b.html#nowhere">bad anchor</a> <a href="c.html">bad page</a>', encoding="utf-8")
    assert broken_links(tmp_path) == ["a.html: b.html#nowhere (no such anchor)", "a.html: c.html (no such file)"]


def readme_problems(text: str, folder: Path) -> list[str]:
    """Relative links of a README that name no file, and the parts it must show."""
    problems = [f"link to {target}, which does not exist"
                for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
                if not urlsplit(target).scheme and not (folder / target).exists()]
    for part in ("make demo", "make test", "```xml", "```python", "load_dict", "mi-envmap compare"):
        if part not in text:
            problems.append(f"does not show {part!r}")
    return problems


def test_4_readme_links_resolve_and_it_shows_the_short_path():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert readme_problems(text, ROOT) == []
    assert len(text.splitlines()) <= 200


def test_4b_the_readme_check_finds_a_broken_link_and_a_missing_part(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "a.md").write_text("a", encoding="utf-8")
    text = "[a](docs/a.md) [gone](docs/gone.md) [web](https://example.org/x) make demo make test"
    assert readme_problems(text, tmp_path) == [
        "link to docs/gone.md, which does not exist", "does not show '```xml'", "does not show '```python'",
        "does not show 'load_dict'", "does not show 'mi-envmap compare'"]


@pytest.mark.slow
def test_5_the_readme_examples_render(tmp_path):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    (tmp_path / "scene.xml").write_text(re.search(r"```xml\n(.*?)```", text, re.S).group(1), encoding="utf-8")
    rendered = subprocess.run([sys.executable, "-m", "mi_envmap", "render", "scene.xml", "-o", "scene.exr",
                               "--spp", "4"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert rendered.returncode == 0, rendered.stderr[-3000:]
    ran = subprocess.run([sys.executable, "-c", re.search(r"```python\n(.*?)```", text, re.S).group(1)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert ran.returncode == 0, ran.stderr[-3000:]
    assert (tmp_path / "scene.exr").is_file() and (tmp_path / "ball.exr").is_file()
