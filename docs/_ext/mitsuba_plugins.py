"""Sphinx support for the plugin doc blocks of ``mi_envmap/plugins/*.py``, which follow Mitsuba's
documentation form: a title with ``:monosp:`name```, a ``.. pluginparameters::`` list
(name, type, description, and optionally flags), prose, and ``.. tabs::`` with an XML
and a Python example.

- ``.. pluginparameters::`` becomes a table Parameter | Type | Description | Flags;
- ``.. plugin-doc:: MODULE`` inserts the docstring of ``mi_envmap/plugins/MODULE.py``, read from
  the source (the plugin classes need a Mitsuba variant to be imported; their doc
  block does not);
- :data:`RST_PROLOG`: the substitutions ``|string|``, ``|float|``, ... and the role
  ``:monosp:`` (``conf.py`` sets it as ``rst_prolog``).
"""

from __future__ import annotations

import ast
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives
from docutils.statemachine import StringList

PLUGINS = Path(__file__).resolve().parents[2] / "mi_envmap" / "plugins"
HEADER = ("Parameter", "Type", "Description", "Flags")
#: Mitsuba's type and flag substitutions, as its documentation writes them.
SUBSTITUTIONS = {
    "string": "string", "int": "integer", "float": "float", "bool": "boolean",
    "transform": "transform", "tensor": "tensor", "bitmap": "mi.Bitmap", "point": "point",
    "spectrum": "spectrum or texture", "texture": "texture", "bsdf": "BSDF", "film": "film",
    "sampler": "sampler", "exposed": "exposed", "differentiable": "differentiable",
    "discontinuous": "discontinuous",
}
RST_PROLOG = ".. role:: monosp(literal)\n\n" + "\n".join(
    f".. |{name}| replace:: *{text}*" for name, text in SUBSTITUTIONS.items()) + "\n"


def plugin_docstring(module: str) -> str:
    """The module docstring of ``mi_envmap/plugins/<module>.py``, read without importing it."""
    path = PLUGINS / f"{module}.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    text = ast.get_docstring(tree, clean=True)
    if not text:
        raise ValueError(f"{path} has no module docstring")
    return text


class PluginParameters(Directive):
    """A list of (name, type, description[, flags]) items, as a four-column table."""

    has_content = True

    def run(self):
        holder = nodes.Element()
        self.state.nested_parse(self.content, self.content_offset, holder)
        if len(holder) != 1 or not isinstance(holder[0], nodes.bullet_list):
            raise self.error("pluginparameters: the content must be one bullet list of rows")
        rows = []
        for item in holder[0]:
            cells = [list(cell.children) for cell in item[0]] if len(item) == 1 and \
                isinstance(item[0], nodes.bullet_list) else None
            if cells is None or not 3 <= len(cells) <= 4:
                raise self.error("pluginparameters: each row is a list of 3 or 4 cells "
                                 "(name, type, description[, flags])")
            rows.append(cells + [[]] * (4 - len(cells)))
        return [self.table(rows)]

    @staticmethod
    def table(rows) -> nodes.table:
        group = nodes.tgroup(cols=len(HEADER))
        group += [nodes.colspec(colwidth=width) for width in (14, 12, 60, 14)]
        head = nodes.row()
        head += [nodes.entry("", nodes.paragraph(text=text)) for text in HEADER]
        group += nodes.thead("", head)
        body = nodes.tbody()
        for cells in rows:
            row = nodes.row()
            row += [nodes.entry("", *cell) for cell in cells]
            body += row
        group += body
        table = nodes.table(classes=["pluginparameters"])
        table += group
        return table


class PluginDoc(Directive):
    """Insert a plugin module's doc block where the directive stands (its titles become
    sections of the page)."""

    required_arguments = 1

    def run(self):
        module = self.arguments[0]
        source = str(PLUGINS / f"{module}.py")
        self.state.document.settings.record_dependencies.add(source)
        self.state_machine.insert_input(StringList(plugin_docstring(module).splitlines(), source), source)
        return []


def setup(app):
    directives.register_directive("pluginparameters", PluginParameters)
    directives.register_directive("plugin-doc", PluginDoc)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
