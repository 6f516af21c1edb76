"""What the package's layout proves: each fact has one home, and arrows point down.

1. every module of ``mi_envmap`` imports;
2. the import graph of the package (imports inside functions included) has no cycle,
   ``mi_envmap.param`` imports nothing of the package but itself and the errors, and
   every arrow between the package's folders runs down :data:`LAYERS`;
3. no module outside ``mi_envmap/param/`` names a parameterization: no string literal
   equal to a registered name or to its plugin name (the registry is the only list);
4. the version is written once, in pyproject.toml: ``mi_envmap.__version__`` is the
   installed package's metadata, and no source file assigns a version literal;
5. tests/ mirrors the package: each of its folders is a folder of the package, only the
   tests of the package as a whole sit at its top, and its one conftest.py holds the
   shared fixtures.
"""

from __future__ import annotations

import ast
import re
import importlib
from pathlib import Path

import pytest

from mi_envmap.param import PARAMETERIZATIONS
from mi_envmap.mitsuba.registry import PLUGIN_MODULES, plugin_module

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mi_envmap"
PLUGINS = PACKAGE / "plugins"
#: Literals still to move, in modules whose owners switch them to the param facts
#: (``singular_zone``, ``mitsuba_envmap``, ``param.DEFAULT``, the classes' ``name``):
#: the test holds them to exactly these, so that none is added and each removal is seen.
PENDING = {
    # the bare-mesh methods' keys (its "cube" method is the cube-map texture)
    "mi_envmap/texturing/bare.py": ["cube"] * 6,
}


#: The package's folders (and top-level modules), bottom first: a module imports only
#: from its own folder and from folders of lower layers. ``""`` is ``mi_envmap/__init__``,
#: which imports only the runtime set-up and the errors eagerly.
LAYERS = (
    ("errors", "kernels"),
    ("param",),
    ("limits",),
    ("io",),
    ("_runtime",),
    ("",),
    ("maps",),
    ("mitsuba",),
    ("polycube",),
    ("measure",),
    ("optics",),
    ("plugins",),
    ("report",),
    ("compare",),
    ("jobs",),
    ("inverse", "sweep", "texturing"),
    ("cli",),
    ("entry",),
    ("__main__",),
)


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of the folder (or top-level module) of ``module``."""
    top = module.split(".")[1] if "." in module else ""
    return next(i for i, names in enumerate(LAYERS) if top in names)


def upward_arrows(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """The imports from a module into a folder of its own layer or above, other than its own."""
    def folder(m):
        return m.split(".")[1] if "." in m else ""
    return sorted((m, t) for m, targets in graph.items() for t in targets
                  if folder(m) != folder(t) and layer_of(t) >= layer_of(m))


def module_name(path: Path) -> str:
    """The dotted name of a source file."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def sources() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str, path: Path, known) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its source."""
    found = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = sources()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected sets of more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


# 1. --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(n for n in sources()
                                         if not n.startswith("mi_envmap.plugins") and not n.endswith("__main__")))
def test_1_every_module_imports(name):
    importlib.import_module(name)


@pytest.mark.parametrize("name", PLUGIN_MODULES)
def test_1b_every_plugin_module_imports_and_exports_its_plugins(name):
    table = plugin_module(name).mitsuba_plugins()
    assert table and all(kind in ("emitter", "bsdf", "texture", "sensor") for kind, _ in table.values())


def test_1c_the_registry_lists_every_plugin_module():
    files = {p.stem for p in PLUGINS.glob("*.py") if not p.name.startswith("_")}
    assert files == set(PLUGIN_MODULES)


# 2. --------------------------------------------------------------------------------------
def test_2_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert "mi_envmap.maps.sources" in graph["mi_envmap.maps.envmap"]  # the parser sees the arrows
    assert cycles(graph) == []
    # negative control: the arrow sources -> envmap that this package once had is a cycle
    graph["mi_envmap.maps.sources"] = graph["mi_envmap.maps.sources"] | {"mi_envmap.maps.envmap"}
    assert ["mi_envmap.maps.envmap", "mi_envmap.maps.sources"] in cycles(graph)


def test_2c_arrows_run_down_the_layers():
    graph = import_graph()
    assert {m.split(".")[1] for m in graph if "." in m} <= {n for names in LAYERS for n in names}
    assert upward_arrows(graph) == []
    # negative control: a parameterization importing a map, or two folders of one layer
    graph["mi_envmap.param.base"] = graph["mi_envmap.param.base"] | {"mi_envmap.maps.envmap"}
    graph["mi_envmap.sweep.cells"] = graph["mi_envmap.sweep.cells"] | {"mi_envmap.texturing.pages"}
    assert upward_arrows(graph) == [("mi_envmap.param.base", "mi_envmap.maps.envmap"),
                                    ("mi_envmap.sweep.cells", "mi_envmap.texturing.pages")]


def test_2b_parameterizations_depend_on_nothing_above_them():
    graph = import_graph()
    for name, targets in graph.items():
        if name.startswith("mi_envmap.param"):
            assert all(t.startswith("mi_envmap.param") or t in ("mi_envmap.errors", "mi_envmap.kernels")
                       for t in targets), (name, targets)


# 3. --------------------------------------------------------------------------------------
def name_literals(path: Path) -> list[str]:
    """The string literals of ``path`` that are a parameterization's name or plugin name."""
    names = set(PARAMETERIZATIONS) | {p.plugin_name for p in PARAMETERIZATIONS.values()}
    return [node.value for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in names]


def test_3_no_module_outside_param_names_a_parameterization():
    found = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith("mi_envmap/param/"):
            continue
        literals = name_literals(path)
        if literals or rel in PENDING:
            found[rel] = sorted(literals)
    assert found == {rel: sorted(names) for rel, names in PENDING.items()}


def test_3b_the_check_sees_a_name_literal(tmp_path):
    """Negative control: a module that branches on a name is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text('def f(p):\n    return 2 if p.name == "latlong" else 1\n', encoding="utf-8")
    assert name_literals(bad) == ["latlong"]


# 4. --------------------------------------------------------------------------------------
def version_literals(path: Path) -> list[str]:
    """The release numbers (``1.2``, ``0.2.0rc1``) that ``path`` assigns to a name holding a
    version (an unknown one, ``0+unknown``, is none)."""
    return [node.value.value for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str) and re.fullmatch(r"\d+(\.\d+)+\S*", node.value.value)
            and any(isinstance(t, ast.Name) and "version" in t.id.lower() for t in node.targets)]


def test_4_the_version_is_written_once_in_pyproject():
    from importlib import metadata

    import mi_envmap
    declared = re.search(r'^version = "([^"]+)"$', (ROOT / "pyproject.toml").read_text(encoding="utf-8"), re.M)
    assert mi_envmap.__version__ == metadata.version("mi-envmap") == declared.group(1)
    assert {p.relative_to(ROOT).as_posix(): version_literals(p)
            for p in PACKAGE.rglob("*.py") if version_literals(p)} == {}


def test_4b_the_check_sees_a_version_literal(tmp_path):
    """Negative control: a second version string is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text('__version__ = "0.2.0"\nfallback = "0+unknown"\n', encoding="utf-8")
    assert version_literals(bad) == ["0.2.0"]


# 5. --------------------------------------------------------------------------------------
#: The test files of the package as a whole, at the top of tests/ (every other one sits in
#: the folder of the package folder it tests).
WHOLE_PACKAGE_TESTS = {"test_layout.py", "test_docs.py", "test_jit_debug.py"}


def misplaced_tests(tests: Path, package: Path) -> list[str]:
    """What breaks the mirror: a folder of ``tests`` that is not a folder of ``package``, a
    test file at the top that is not a whole-package one, a second conftest.py."""
    folders = {p.name for p in package.iterdir() if (p / "__init__.py").is_file()}
    bad = [p.name for p in tests.iterdir() if p.is_dir() and p.name != "__pycache__" and p.name not in folders]
    bad += [p.name for p in tests.glob("test_*.py") if p.name not in WHOLE_PACKAGE_TESTS]
    bad += [p.relative_to(tests).as_posix() for p in tests.rglob("conftest.py") if p.parent != tests]
    return sorted(bad)


def test_5_tests_mirror_the_package_with_one_conftest():
    assert misplaced_tests(ROOT / "tests", PACKAGE) == []


def test_5b_the_check_sees_a_misplaced_test(tmp_path):
    """Negative control: a folder the package lacks, a test file left at the top and a
    second conftest are each reported."""
    package, tests = tmp_path / "pkg", tmp_path / "tests"
    (package / "maps").mkdir(parents=True)
    (package / "maps" / "__init__.py").write_text("")
    for name in ("maps/test_a.py", "maps/conftest.py", "shapes/test_b.py", "test_c.py", "test_docs.py"):
        (tests / name).parent.mkdir(parents=True, exist_ok=True)
        (tests / name).write_text("")
    assert misplaced_tests(tests, package) == ["maps/conftest.py", "shapes", "test_c.py"]
