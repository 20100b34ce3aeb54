"""Sphinx configuration of the cx_bodysize documentation.

Build (warnings are errors), from the repository root::

    python -m sphinx -W --keep-going -b html docs /tmp/cx_bodysize_docs

Pages are Markdown (MyST); the API reference is generated from the numpydoc docstrings
(autodoc + napoleon) by the ``api-modules`` directive below, which walks a package so that
a new module is documented without editing ``api.md``.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# Autodoc imports robot_bridge.viz, which imports pyplot: never open a window.
os.environ.setdefault("MPLBACKEND", "Agg")

project = "cx_bodysize"
author = "the cx_bodysize authors"
copyright = "2024, the cx_bodysize authors"  # noqa: A001 - Sphinx's name
release = "0.2.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_ivar = True  # dataclass "Attributes" as fields, not duplicate attribute entries
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_default_options = {"members": True, "show-inheritance": False}

html_theme = "furo"  # a maintained theme; it wraps long code lines in a scroll box
html_static_path: list[str] = []
html_title = "cx_bodysize"


def _modules(package: str) -> list[str]:
    pkg = importlib.import_module(package)
    names = [package]
    if hasattr(pkg, "__path__"):
        names += sorted(m.name for m in pkgutil.walk_packages(pkg.__path__, package + "."))
    return names


def _own_and_reexported(modname: str) -> tuple[list[str], list[str]]:
    """Public names defined in ``modname`` and those it only re-exports from elsewhere."""
    mod = importlib.import_module(modname)
    own, foreign = [], []
    for name in getattr(mod, "__all__", []):
        obj = getattr(mod, name)
        home = getattr(obj, "__module__", None) if (inspect.isclass(obj) or callable(obj)) else None
        (foreign if home not in (None, modname) else own).append(name)
    return own, foreign


#: The internals: modules a user of the package does not call (engines, caches, the command
#: line's parser, helpers of the experiments). ``api.md`` leaves them out and
#: ``api_internals.md`` documents only them.
INTERNAL_MODULES = (
    "cx_bodysize.engine",
    "cx_bodysize.standalone",
    "cx_bodysize.cli",
    "cx_bodysize.validation",
    "robot_bridge.experiments.common",
    "robot_bridge.stepper",
)


def _internal(modname: str) -> bool:
    return any(modname == m or modname.startswith(m + ".") for m in INTERNAL_MODULES)


class ApiModules(SphinxDirective):
    """``api-modules PACKAGE``: one section per module of PACKAGE, members from ``__all__``.

    With ``:part: public`` the internal modules (`INTERNAL_MODULES`) are left out, with
    ``:part: internals`` only they are documented. A name a module re-exports from another
    module is listed with a link, not documented twice (Sphinx warns about duplicate
    descriptions, and the build treats warnings as errors).
    """

    required_arguments = 1
    option_spec = {"part": lambda arg: arg.strip()}

    def run(self) -> list[nodes.Node]:
        lines: list[str] = []
        part = self.options.get("part", "all")
        for modname in _modules(self.arguments[0]):
            if (part == "public" and _internal(modname)) or (
                part == "internals" and not _internal(modname)
            ):
                continue
            own, foreign = _own_and_reexported(modname)
            title = f"``{modname}``"
            lines += [title, "-" * len(title), "", f".. automodule:: {modname}"]
            if foreign:
                lines.append(f"   :exclude-members: {', '.join(foreign)}")
            if not own and foreign:
                lines.append("   :no-members:")
            lines.append("")
            if foreign:
                refs = ", ".join(f":py:obj:`~{_home(modname, n)}`" for n in foreign)
                lines += [f"Also exported here: {refs}.", ""]
        content = StringList(lines, source=f"<api-modules {self.arguments[0]}>")
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(self.state, content, node)
        return node.children


def _home(modname: str, name: str) -> str:
    obj = getattr(importlib.import_module(modname), name)
    return f"{obj.__module__}.{getattr(obj, '__qualname__', name)}"


_LITERAL = re.compile(r"(``.*?``)")
_ABS = re.compile(r"(?<!\\)\|([^|\n`]+?)(?<!\\)\|")
_SECTION = {"Parameters", "Attributes", "Other Parameters", "Returns", "Yields", "Raises"}


def _numpydoc_tolerance(app, what, name, obj, options, lines: list[str]) -> None:
    """Two habits of this project's docstrings that numpydoc text allows but RST does not.

    * ``|x|`` for an absolute value (``|k_est - k|``) reads as an RST substitution: the
      bars are escaped outside literals.
    * A parameter line that names many fields and wraps (``a_kg, b_kg,`` then
      ``c_kg : float, kg``) is joined into one line, as numpydoc's own parser would need.
    """
    out: list[str] = []
    section = None
    for i, line in enumerate(lines):
        stripped = line.strip()
        if i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"} and stripped:
            section = stripped
        parts = _LITERAL.split(line)
        line = "".join(p if p.startswith("``") else _ABS.sub(r"\\|\1\\|", p) for p in parts)
        prev = out[-1] if out else ""
        if (
            section in _SECTION
            and prev.rstrip().endswith(",")
            and ":" not in prev
            and stripped
            and len(line) - len(line.lstrip()) == len(prev) - len(prev.lstrip())
        ):
            out[-1] = prev.rstrip() + " " + stripped
            continue
        out.append(line)
    lines[:] = out


def _skip_namedtuple_fields(app, what, name, obj, skip, options):
    """NamedTuple fields are documented in their class's Attributes section; autodoc's
    own entries for them ("Alias for field number 0") only repeat them, and two classes
    with a field of one name (``alpha``) make every ``alpha`` in a type ambiguous."""
    doc = getattr(obj, "__doc__", None) or ""
    if doc.startswith("Alias for field number"):
        return True
    return None


def setup(app):
    app.add_directive("api-modules", ApiModules)
    app.connect("autodoc-skip-member", _skip_namedtuple_fields)
    # Before napoleon (priority 500) turns the numpydoc sections into RST.
    app.connect("autodoc-process-docstring", _numpydoc_tolerance, priority=100)
    return {"parallel_read_safe": True}
