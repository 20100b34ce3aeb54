"""Sphinx configuration of the cx_bodysize documentation.

Build (nitpicky, warnings are errors), from the repository root::

    python -m sphinx -n -W --keep-going -b html docs docs/_build/html

Pages are Markdown (MyST, through myst-nb); the tutorials are the notebooks of
``notebooks/``, executed at build time, and so are the scripts of ``examples/``, the
gallery (sphinx-gallery). ``CX_BODYSIZE_DOCS_EXECUTE`` says how: ``cache``, the default,
runs a notebook or an example again only when it changed; ``force`` always; ``off`` shows
them without outputs, for a fast build of the other pages.

The API reference is generated from the numpydoc docstrings (autodoc + napoleon): a page
per module (``docs/api/MODULE.md``) and per main class (`MAIN_CLASSES`), which
`_write_api_pages` writes at the start of every build from the packages, so that a new
module is documented without editing a page. ``api.md`` and ``api_internals.md`` list them
with the ``api-modules`` directive below.
"""

from __future__ import annotations

import builtins
import dataclasses
import importlib
import inspect
import json
import os
import pkgutil
import re
import sys
import warnings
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
    "myst_nb",  # MyST Markdown pages and the executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",  # examples/ as a gallery
]
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints", "jupyter_execute", "gallery/*.ipynb"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

# -- the tutorials: notebooks/ executed by myst-nb ------------------------------------------
#: How the notebooks run at build time (myst-nb's ``nb_execution_mode``).
nb_execution_mode = os.environ.get("CX_BODYSIZE_DOCS_EXECUTE", "cache")
nb_execution_timeout = 300  # s, a cell
nb_execution_raise_on_error = True  # a failing cell fails the build
nb_execution_show_tb = True
nb_execution_in_temp = True  # whatever a notebook writes stays out of the repository
#: Every notebook runs on a kernel of the interpreter that builds the site (see
#: `_docs_kernel`), whatever kernels the machine has installed.
nb_kernel_rgx_aliases = {".*": "cx-bodysize-docs"}
nb_merge_streams = True

# -- the gallery: examples/ run by sphinx-gallery -------------------------------------------
#: Where sphinx-gallery writes the gallery's pages, in the source folder as it requires
#: (``docs/.gitignore`` keeps them out of git).
GALLERY_DIR = "gallery"
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": GALLERY_DIR,
    "filename_pattern": r"/plot_",
    # ``off`` shows the code without running it; ``cache`` runs a script again only when
    # it changed (sphinx-gallery's checksums); ``force`` runs every one.
    "plot_gallery": nb_execution_mode != "off",
    "run_stale_examples": nb_execution_mode == "force",
    "abort_on_example_error": True,  # a failing example fails the build
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "show_memory": False,
    "show_signature": False,
}

# -- cross-references: nitpicky (-n) builds resolve every one --------------------------------
nitpicky = True
#: Other projects' objects are named, not linked: the build has no intersphinx inventories
#: (it must build offline). Names under these packages are not checked.
EXTERNAL_PACKAGES = (
    "numpy",
    "scipy",
    "pymunk",
    "pandas",
    "matplotlib",
    "brian2",
    "gymnasium",
    "dask",
    "distributed",
    "pynwb",
    "neo",
    "quantities",
    "pathlib",
    "enum",
    "dataclasses",
    "collections",
    "concurrent",
    "threading",
    "subprocess",
    "ctypes",
    "typing_extensions",
    "ipywidgets",
    "elephant",
    "brian2tools",
    "nwbinspector",
)
nitpick_ignore_regex = [(r"py:.*", rf"({'|'.join(EXTERNAL_PACKAGES)})(\..+)?")]

napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_ivar = True  # dataclass "Attributes" as fields, not duplicate attribute entries
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_default_options = {"members": True, "show-inheritance": False}
#: Signatures show defaults as written in the source (``config=DEFAULT``), not as their
#: expanded reprs (``config=AccuracyConfig(n=240, ..., neuron=IzhikevichParams(...))``).
autodoc_preserve_defaults = True

html_theme = "furo"  # a maintained theme; it wraps long code lines in a scroll box
html_static_path: list[str] = []
html_title = "cx_bodysize"


def _quiet_dependencies(app) -> None:
    """The examples run in this process: Brian2's use of pyparsing's old names would print
    a deprecation warning into every example's output (the tests ignore them too,
    setup.cfg). Set when the build starts: Sphinx reads this file under its own warning
    filters, which it puts back afterwards."""
    warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"(brian2|pyparsing)\b")


def _docs_kernel(app) -> None:
    """A Jupyter kernelspec for this very interpreter, with matplotlib's inline backend.

    The kernel named in the notebooks (``python3``) may be another Python or none at all on
    a machine; the alias in ``nb_kernel_rgx_aliases`` sends every notebook to this one.
    This process draws with Agg (above), the kernel inline, as in Jupyter.
    """
    root = Path(app.doctreedir) / "jupyter"
    spec = root / "kernels" / "cx-bodysize-docs"
    spec.mkdir(parents=True, exist_ok=True)
    kernel = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "cx_bodysize docs",
        "language": "python",
        "env": {"MPLBACKEND": "module://matplotlib_inline.backend_inline"},
    }
    (spec / "kernel.json").write_text(json.dumps(kernel))
    os.environ["JUPYTER_PATH"] = os.pathsep.join(
        [str(root)] + [p for p in os.environ.get("JUPYTER_PATH", "").split(os.pathsep) if p]
    )


def _write_execution_report(app, exception) -> None:
    """``nb_execution.json`` in the output folder: each executed notebook's time and state.

    myst-nb keeps the same figures for its ``nb-exec-table``; the test suite reads this
    file to hold every tutorial to its time limit.
    """
    if exception is not None:
        return
    from myst_nb.sphinx_ import NbMetadataCollector

    report = {}
    for docname, data in NbMetadataCollector.get_doc_data(app.env).items():
        exec_data = data.get("exec_data")
        if exec_data:
            report[docname] = {
                key: exec_data.get(key) for key in ("method", "runtime", "succeeded", "error")
            }
    tmp = Path(app.outdir) / "nb_execution.json.tmp"
    tmp.write_text(json.dumps(report, indent=1, sort_keys=True))
    tmp.replace(Path(app.outdir) / "nb_execution.json")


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
#: line's parser, helpers of the experiments, the experiments' parts of the generated pages
#: and their formatting). ``api.md`` leaves them out and
#: ``api_internals.md`` documents only them.
INTERNAL_MODULES = (
    "cx_bodysize.engine",
    "cx_bodysize.standalone",
    "cx_bodysize.cli",
    "cx_bodysize.validation",
    "cx_bodysize.pages",
    "cx_bodysize.report_format",
    "robot_bridge.experiments.common",
    "robot_bridge.stepper",
)


def _internal(modname: str) -> bool:
    """One of `INTERNAL_MODULES` or inside one, or an experiment's report module (named
    ``report`` or ``*_report``: its parts of the generated pages, see cx_bodysize.pages)."""
    if modname.rpartition(".")[2].endswith("report"):
        return True
    return any(modname == m or modname.startswith(m + ".") for m in INTERNAL_MODULES)


#: The classes a user builds on, each on a page of its own beside its module's page.
MAIN_CLASSES = (
    "cx_bodysize.pb.ParallaxNetwork",
    "cx_bodysize.model.BodySizeModel",
    "cx_bodysize.model.MultiOutputModel",
    "cx_bodysize.model.OutputModel",
    "cx_bodysize.output.DecisionNeuron",
    "cx_bodysize.output.OutputNeurons",
    "cx_bodysize.cx.CentralComplex",
    "cx_bodysize.eb.EllipsoidBody",
    "cx_bodysize.fb.FanShapedBody",
    "cx_bodysize.experiment.Experiment",
    "cx_bodysize.fly.brain.FlyBrain",
    "robot_bridge.scene.CatchScene",
    "robot_bridge.agent.BodySizeAgent",
    "robot_bridge.tasks.catch.CatchEnv",
    "robot_bridge.tasks.gap.GapEnv",
    "robot_bridge.darwin.DarwinOP",
    "robot_bridge.camera.PinholeCamera",
    "robot_bridge.loop.CatchLoop",
    "robot_bridge.arena.TopViewArena",
)
#: Main classes whose pages list what they inherit too: the two faces of the one model
#: (their files, copies and network are OutputModel's).
OPTIONS_OF = {
    "cx_bodysize.model.BodySizeModel": "   :inherited-members:",
    "cx_bodysize.model.MultiOutputModel": "   :inherited-members:",
}
#: The folder of the generated API pages, and the first line of each, by which
#: `_write_api_pages` knows its own pages (and removes those of a module that is gone).
API_DIR = "api"
_GENERATED = "% Generated by docs/conf.py (_write_api_pages) from the packages: do not edit."
PACKAGES = ("cx_bodysize", "robot_bridge")


def _main_classes(modname: str) -> list[str]:
    return [c.rpartition(".")[2] for c in MAIN_CLASSES if c.rpartition(".")[0] == modname]


def _api_pages() -> dict[str, str]:
    """Each generated API page (its path under ``docs/``) and its text."""
    pages = {}
    for package in PACKAGES:
        for modname in _modules(package):
            body = [f"# `{modname}`", "", "```{eval-rst}", f".. api-module:: {modname}", "```"]
            pages[f"{API_DIR}/{modname}.md"] = "\n".join([_GENERATED, "", *body, ""])
            for name in _main_classes(modname):
                body = [
                    f"# `{name}`",
                    "",
                    "```{eval-rst}",
                    f".. py:currentmodule:: {modname}",
                    "",
                    f".. autoclass:: {modname}.{name}",
                    *([OPTIONS_OF[cls]] if (cls := f"{modname}.{name}") in OPTIONS_OF else []),
                    "```",
                ]
                pages[f"{API_DIR}/{modname}.{name}.md"] = "\n".join([_GENERATED, "", *body, ""])
    return pages


def _write_api_pages(app) -> None:
    """Write the API pages that changed and remove the generated ones of modules that are
    gone; a page left as it was keeps its place in an incremental build."""
    folder = Path(app.srcdir) / API_DIR
    folder.mkdir(exist_ok=True)
    pages = _api_pages()
    for rel, text in pages.items():
        path = Path(app.srcdir) / rel
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            # Atomic, through a file of this process: a build running beside this one (the
            # tests build the site twice at once) reads a whole page and writes its own.
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(path)
    for path in folder.glob("*.md"):
        if f"{API_DIR}/{path.name}" not in pages:
            try:
                if path.read_text(encoding="utf-8").startswith(_GENERATED):
                    path.unlink()
            except FileNotFoundError:
                pass  # removed by a build beside this one


#: The pages that list the modules (the ``api-modules`` directive): read again at every
#: build, since a module added or removed changes no file of theirs.
API_INDEX_PAGES = ("api", "api_internals")


def _api_index_outdated(app, env, added, changed, removed) -> list[str]:
    return [name for name in API_INDEX_PAGES if name in env.all_docs]


def _summary(modname: str) -> str:
    """The summary of a module's docstring (its first paragraph), on one line."""
    doc = inspect.getdoc(importlib.import_module(modname)) or ""
    return " ".join(doc.split("\n\n")[0].split())


class ApiModules(SphinxDirective):
    """``api-modules PACKAGE``: a table of the modules of PACKAGE, each with the first
    sentence of its docstring and a link to its page, and a toctree of those pages.

    With ``:part: public`` the internal modules (`INTERNAL_MODULES`) are left out, with
    ``:part: internals`` only they are listed.
    """

    required_arguments = 1
    option_spec = {"part": lambda arg: arg.strip()}

    def run(self) -> list[nodes.Node]:
        part = self.options.get("part", "all")
        names = [
            m
            for m in _modules(self.arguments[0])
            if part == "all" or (part == "internals") == _internal(m)
        ]
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 1 3", "", "   * - module"]
        lines += ["     - what it is for"]
        for modname in names:
            link = f":doc:`{modname} <{API_DIR}/{modname}>`"
            lines += [f"   * - {link}", f"     - {_summary(modname)}"]
        lines += ["", ".. toctree::", "   :hidden:", "   :maxdepth: 1", ""]
        lines += [f"   {API_DIR}/{modname}" for modname in names]
        return _parse(self, lines, f"<api-modules {self.arguments[0]}>")


class ApiModule(SphinxDirective):
    """``api-module MODULE``: the module's docstring and the members of its ``__all__``.

    A main class (`MAIN_CLASSES`) is listed with a link to its own page. A name the module
    re-exports from another module is listed with a link, not documented twice (Sphinx
    warns about duplicate descriptions, and the build treats warnings as errors).
    """

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        modname = self.arguments[0]
        own, foreign = _own_and_reexported(modname)
        main = _main_classes(modname)
        lines = [f".. automodule:: {modname}", "   :no-members:", ""]
        if main:
            refs = ", ".join(f":py:class:`~{modname}.{n}`" for n in main)
            lines += [f"Classes on a page of their own: {refs}.", ""]
            lines += [".. toctree::", "   :hidden:", ""]
            lines += [f"   {modname}.{n}" for n in main] + [""]
        if foreign:
            refs = ", ".join(f":py:obj:`~{_home(modname, n)}`" for n in foreign)
            lines += [f"Also exported here: {refs}.", ""]
        module = importlib.import_module(modname)
        commented = _attr_docs(modname)
        for name in _source_order(modname, [n for n in own if n not in main]):
            directive = _autodoc_directive(getattr(module, name))
            # As automodule: a constant is documented where a ``#:`` comment says what it is.
            if directive != "autodata" or name in commented:
                lines += [f".. {directive}:: {modname}.{name}", ""]
        return _parse(self, lines, f"<api-module {modname}>")


def _parse(directive: SphinxDirective, lines: list[str], source: str) -> list[nodes.Node]:
    content = StringList(lines, source=source)
    node = nodes.section()
    node.document = directive.state.document
    nested_parse_with_titles(directive.state, content, node)
    return node.children


def _autodoc_directive(obj) -> str:
    """The autodoc directive that documents ``obj`` as ``automodule`` would."""
    target = inspect.unwrap(obj) if callable(obj) else obj
    if inspect.isclass(target):
        return "autoexception" if issubclass(target, BaseException) else "autoclass"
    if inspect.isroutine(target):
        return "autofunction"
    return "autodata"


def _attr_docs(modname: str) -> set[str]:
    """The module-level names of ``modname`` with a ``#:`` comment or a docstring."""
    from sphinx.pycode import ModuleAnalyzer

    try:
        docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
    except Exception:  # noqa: BLE001 - no source to read
        return set()
    return {name for (scope, name) in docs if not scope}


def _source_order(modname: str, names: list[str]) -> list[str]:
    """``names`` in the order they are defined in the module (autodoc's ``bysource``)."""
    from sphinx.pycode import ModuleAnalyzer

    try:
        analyzer = ModuleAnalyzer.for_module(modname)
        analyzer.analyze()
        order = analyzer.tagorder
    except Exception:  # noqa: BLE001 - no source to read: keep the order of __all__
        return names
    return sorted(names, key=lambda n: order.get(n, len(order)))


def _home(modname: str, name: str) -> str:
    obj = getattr(importlib.import_module(modname), name)
    return f"{obj.__module__}.{getattr(obj, '__qualname__', name)}"


_LITERAL = re.compile(r"(``.*?``)")
_ABS = re.compile(r"(?<!\\)\|([^|\n`]+?)(?<!\\)\|")
#: Sections of entries, whose wrapped name lines are joined.
_SECTION = {"Parameters", "Attributes", "Other Parameters", "Returns", "Yields", "Raises"}
#: Sections whose entries give a type (``name : type``).
_TYPED_SECTIONS = _SECTION - {"Raises"}
_IDENT = re.compile(r"[A-Za-z_][\w.]*\Z")
_TYPE_DELIMS = re.compile(r"(\s+or\s+|\s+of\s+|\s*->\s*|\s*\|\s*)")


def _top_level_split(spec: str) -> list[str]:
    """``spec`` split at the commas outside brackets, braces and quotes."""
    parts, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(spec):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(spec[start:i].strip())
            start = i + 1
    parts.append(spec[start:].strip())
    return [p for p in parts if p]


def _is_type_name(word: str) -> bool:
    """A word of a numpydoc type that names a class: a builtin, ``None``, or a class of
    ours or another project's (capitalised or dotted). Units (``m``, ``ms``), numpydoc's
    own words (``optional``, ``array_like``, ``sequence``) and shapes are not."""
    if word == "None" or inspect.isclass(getattr(builtins, word, None)):
        return True
    if word in _CAPITAL_UNITS:
        return False
    return "." in word.strip(".") or word[:1].isupper()


#: Units that begin with a capital letter, which `_is_type_name` would take for classes.
_CAPITAL_UNITS = {"Hz", "N", "J", "W", "V", "K", "Pa", "GHz", "MHz", "kHz"}


def _emphasis(text: str) -> str:
    """``text`` in italics (as Sphinx sets a type), its markup characters escaped."""
    text = text.strip().replace("\\", "\\\\").replace("*", "\\*").replace("`", "\\`")
    return f"*{text}*" if text else ""


def _type_markup(spec: str) -> str:
    """A numpydoc type (``float, m, > 0``; ``int or numpy.random.Generator, optional``) as
    RST in which only the class names are cross-references.

    Sphinx makes every comma-separated word of a plain type field a class reference, so a
    nitpicky build would look for classes named ``m``, ``optional`` or ``> 0``. A field
    with markup is rendered as written: the class names get ``:py:class:`` and the rest
    (units, ranges, shapes, sets of values) is set in italics, as Sphinx sets types.
    """
    out = []
    for part in _top_level_split(spec):
        words = _TYPE_DELIMS.split(part)
        idents = words[::2]
        if all(_IDENT.match(w) or (w.startswith("{") and w.endswith("}")) for w in idents):
            rendered = []
            for i, w in enumerate(words):
                if i % 2:
                    rendered.append(w)
                elif _is_type_name(w):
                    rendered.append(f":py:class:`{w}`")
                else:
                    rendered.append(_emphasis(w))
            out.append("".join(rendered))
        else:
            out.append(_emphasis(part))
    return ", ".join(out)


def _numpydoc_tolerance(app, what, name, obj, options, lines: list[str]) -> None:
    """Habits of this project's docstrings that numpydoc text allows but RST does not.

    * ``|x|`` for an absolute value (``|k_est - k|``) reads as an RST substitution: the
      bars are escaped outside literals.
    * A parameter line that names many fields and wraps (``a_kg, b_kg,`` then
      ``c_kg : float, kg``) is joined into one line, as numpydoc's own parser would need.
    * The types of the typed sections are given markup (`_type_markup`), so that units
      and ranges in them are not taken for class names.
    * A parameter line that names several parameters (``alpha, beta : float, rad``) becomes
      one entry per name with the same description: Sphinx would take the first name for
      a type.
    * An attribute's docstring is prose: napoleon would read the text before a first
      colon (``Silent, and an attempt failed: ...``) as its type, so it is kept from
      napoleon (`_restore_attribute_prose`); its type comes from the annotation.
    """
    if what in ("attribute", "data", "property"):
        _ATTRIBUTE_PROSE[name] = [_escape_bars(line) for line in lines]
    out: list[str] = []
    section = None
    for i, line in enumerate(lines):
        stripped = line.strip()
        if i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"} and stripped:
            section = stripped
        line = _escape_bars(line)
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
    typed = []
    section = None
    entry_indent = None
    for i, line in enumerate(out):
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if i + 1 < len(out) and set(out[i + 1].strip()) == {"-"} and stripped:
            section, entry_indent = stripped, None
        elif stripped and set(stripped) == {"-"}:
            pass
        elif section in _TYPED_SECTIONS and stripped:
            if entry_indent is None:
                entry_indent = indent
            if indent == entry_indent:
                head, sep, spec = line.partition(" : ")
                if sep:
                    line = f"{head} : {_type_markup(spec.strip())}"
                elif section in ("Returns", "Yields"):
                    line = " " * indent + _type_markup(stripped)
        typed.append(line)
    lines[:] = _one_entry_per_name(typed)


def _escape_bars(line: str) -> str:
    """``|x|`` outside literals with its bars escaped: an absolute value, not a substitution."""
    parts = _LITERAL.split(line)
    return "".join(p if p.startswith("``") else _ABS.sub(r"\\|\1\\|", p) for p in parts)


def _one_entry_per_name(lines: list[str]) -> list[str]:
    """``a, b : spec`` and its description as ``a : spec`` and ``b : spec``, each with it."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        head, sep, spec = line.partition(" : ")
        names = [n.strip() for n in head.split(",")]
        indent = line[: len(line) - len(line.lstrip())]
        entry = sep or (
            i + 1 < len(lines) and len(lines[i + 1]) - len(lines[i + 1].lstrip()) > len(indent)
        )
        if entry and len(names) > 1 and all(_IDENT.match(n) for n in names):
            j = i + 1
            while j < len(lines) and (
                not lines[j].strip() or len(lines[j]) - len(lines[j].lstrip()) > len(indent)
            ):
                j += 1
            body = lines[i + 1 : j]
            while body and not body[-1].strip():
                body.pop()
            for n in names:
                out += [f"{indent}{n} : {spec}" if sep else f"{indent}{n}", *body]
            out += lines[len(body) + i + 1 : j]
            i = j
            continue
        out.append(line)
        i += 1
    return out


#: An attribute's docstring as it was before napoleon, by the attribute's full name.
_ATTRIBUTE_PROSE: dict[str, list[str]] = {}


def _restore_attribute_prose(app, what, name, obj, options, lines: list[str]) -> None:
    """After napoleon: an attribute's docstring as written (see `_numpydoc_tolerance`)."""
    if name in _ATTRIBUTE_PROSE:
        lines[:] = _ATTRIBUTE_PROSE.pop(name)


def _resolve_by_import(app, env, node, contnode):
    """Resolve a Python reference that names an object by where it is imported.

    ``CatchConfig`` in a module that imports it, or ``robot_bridge.CatchScene`` (a
    re-export), point at the object's home (``robot_bridge.experiments.catch.CatchConfig``),
    where the API reference documents it once.
    """
    if node.get("refdomain") != "py":
        return None
    # A role wrapped across two docstring lines (``:class:`~cx_bodysize.`` then
    # ``BodySizeModel``) names its target with the line break in it.
    target = re.sub(r"\s+", "", node.get("reftarget", "")).lstrip("~.")
    bases = [node.get("py:module"), None]
    if node.get("py:class") and node.get("py:module"):
        bases.insert(0, f"{node['py:module']}.{node['py:class']}")
    for base in bases:
        obj = _lookup(f"{base}.{target}" if base else target)
        if obj is None:
            continue
        home_mod = getattr(obj, "__module__", None)
        qual = getattr(obj, "__qualname__", None)
        if not home_mod or not qual:
            continue
        home = f"{home_mod}.{qual}"
        if home.split(".")[0] in EXTERNAL_PACKAGES:
            return contnode  # another project's object: named, not linked (see above)
        domain = env.get_domain("py")
        found = domain.resolve_xref(env, node["refdoc"], app.builder, "obj", home, node, contnode)
        if found is not None or home == target:
            return found  # (home == target: a wrapped role, or an object not documented)
    # A name that is not imported where it is written: the one documented object so named.
    domain = env.get_domain("py")
    matches = [full for full in domain.objects if full.endswith("." + target)]
    if len(matches) > 1 and node.get("py:module"):
        # ``reset`` in a module's docstring: the one so named in that very module.
        matches = [full for full in matches if full.startswith(node["py:module"] + ".")]
    if len(matches) == 1:
        return domain.resolve_xref(
            env, node["refdoc"], app.builder, "obj", matches[0], node, contnode
        )
    return None


def _lookup(dotted: str):
    """The object that ``dotted`` names, importing its longest module prefix; or None."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except Exception:  # noqa: BLE001 - not a module: try a shorter prefix
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


class _Written:
    """A default as a signature shows it: ``ParallaxParams()``, not its expanded repr."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _short_default(value):
    if not dataclasses.is_dataclass(value) or isinstance(value, type):
        return value
    name = type(value).__name__
    module = sys.modules.get(type(value).__module__)
    for attr, held in vars(module).items() if module else ():
        if held is value and not attr.startswith("_"):
            return _Written(attr)  # a preset: ``neuron=class_2``
    try:
        plain = value == type(value)()
    except Exception:  # noqa: BLE001 - a class with required fields
        plain = False
    return _Written(f"{name}()" if plain else f"{name}(...)")


def _dataclass_signature(app, what, name, obj, options, signature, return_annotation):
    """A dataclass's signature with its parameter defaults short (`_short_default`).

    ``autodoc_preserve_defaults`` reads defaults from the source, and a dataclass's
    ``__init__`` has none: ``AccuracyConfig`` would show ``params=ParallaxParams(n=90, ...,
    neuron=IzhikevichParams(...))``.
    """
    if what != "class" or not dataclasses.is_dataclass(obj) or signature is None:
        return None
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    params = [
        p.replace(annotation=inspect.Parameter.empty, default=_short_default(p.default))
        for p in sig.parameters.values()
    ]
    if all(p.default is q.default for p, q in zip(params, sig.parameters.values(), strict=True)):
        return None
    return str(sig.replace(parameters=params, return_annotation=inspect.Signature.empty)), None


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
    app.add_directive("api-module", ApiModule)
    app.connect("builder-inited", _write_api_pages)
    app.connect("builder-inited", _quiet_dependencies, priority=100)  # before the gallery
    app.connect("env-get-outdated", _api_index_outdated)
    app.connect("autodoc-skip-member", _skip_namedtuple_fields)
    # Before napoleon (priority 500) turns the numpydoc sections into RST.
    app.connect("autodoc-process-docstring", _numpydoc_tolerance, priority=100)
    app.connect("autodoc-process-docstring", _restore_attribute_prose, priority=600)
    app.connect("missing-reference", _resolve_by_import)
    app.connect("autodoc-process-signature", _dataclass_signature)
    app.connect("builder-inited", _docs_kernel)
    app.connect("build-finished", _write_execution_report)
    return {"parallel_read_safe": True}
