"""The documentation: it builds without warnings, covers the API, and stays true to the code.

* ``python -m sphinx -n -W --keep-going -b html docs OUT`` succeeds (nitpicky: every
  cross-reference resolves; warnings are errors) and
  its API reference holds every public name of ``cx_bodysize`` and ``robot_bridge``;
* every public name has a docstring, and every physical argument or field a unit in it;
* the parameter table of ``docs/model.md`` covers the paper's numbers and each row names a
  field that holds the value it states;
* ``docs/reproduction.md`` states the numbers ``cx-bodysize reproduce`` wrote (checked when
  ``results/`` holds a run, as in CI).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json
import math
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGES = ("cx_bodysize", "robot_bridge")

# -- what counts as a unit, and which arguments carry physical quantities -------------------
UNIT = re.compile(
    r"(?<![\w.])(rad|radians?|deg|degrees?|m|mm|cm|ms|s|mV|mV/ms|1/ms|/ms|1/s|px|pixels?|kg|"
    r"N m|Hz|m/s|mm/s|rad/s|metres?|seconds?|millimetres?)(?![\w])"
)
UNIT_SUFFIX = re.compile(r"_(m|mm|cm|ms|s|px|deg|rad|mV|hz|kg|nm|rad_s|mm_s|m_s2)$", re.IGNORECASE)
PHYSICAL_NAMES = {
    "alpha",
    "beta",
    "alphas",
    "betas",
    "v_th",
    "current",
    "duration",
    "distance",
    "angle",
}


def _modules() -> list:
    mods = []
    for package in PACKAGES:
        pkg = importlib.import_module(package)
        mods.append(pkg)
        mods += [
            importlib.import_module(m.name)
            for m in pkgutil.walk_packages(pkg.__path__, package + ".")
        ]
    return mods


def _attr_docs(module) -> set[str]:
    """Names of module-level assignments with a ``#:`` comment or a docstring (as autodoc)."""
    from sphinx.pycode import ModuleAnalyzer

    return {
        name
        for (scope, name) in ModuleAnalyzer.for_module(module.__name__).find_attr_docs()
        if not scope
    }


def _public_objects():
    """(qualified name, object, home module) for each public name, once, under its home module."""
    modules = _modules()
    docs = {m.__name__: _attr_docs(m) for m in modules}
    seen, out = set(), []
    for mod in modules:
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            target = inspect.unwrap(obj) if callable(obj) else obj
            if inspect.isclass(target) or inspect.isroutine(target):
                home = target.__module__
                key = f"{home}.{target.__qualname__}"
            else:  # a constant: its home is the module that documents it
                home = next(
                    (
                        m.__name__
                        for m in modules
                        if name in docs[m.__name__] and getattr(m, name, None) is obj
                    ),
                    mod.__name__,
                )
                key = f"{home}.{name}"
            if key not in seen:
                seen.add(key)
                out.append((key, obj, home, name in docs.get(home, set())))
    return modules, out


def _members(cls):
    """Public methods and properties defined in ``cls`` itself."""
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, property):
            yield name, member.fget
        elif isinstance(member, staticmethod | classmethod):
            yield name, member.__func__
        elif inspect.isfunction(member):
            yield name, member


def _missing_docstrings() -> set[str]:
    modules, objects = _public_objects()
    missing = {m.__name__ for m in modules if not (m.__doc__ or "").strip()}
    for key, obj, _home, attr_doc in objects:
        target = inspect.unwrap(obj) if callable(obj) else obj
        if inspect.isclass(target) or inspect.isroutine(target):
            doc = inspect.getdoc(target)
            if not doc:
                missing.add(key)
                continue
            if inspect.isclass(target):
                missing |= {f"{key}.{n}" for n, f in _members(target) if not inspect.getdoc(f)}
                if dataclasses.is_dataclass(target):
                    # A field may be documented by the dataclass that declares it (a base,
                    # as Summary documents the run's fields of every summary).
                    docs = " ".join(
                        k.__doc__ or "" for k in target.__mro__ if dataclasses.is_dataclass(k)
                    )
                    missing |= {
                        f"{key}: field {f.name}"
                        for f in dataclasses.fields(target)
                        if not re.search(rf"\b{re.escape(f.name)}\b", docs)
                    }
        elif not attr_doc:
            missing.add(key)
    return missing


def test_every_public_name_has_a_docstring():
    """Modules, classes, functions, methods, dataclass fields, and constants (``#:``)."""
    new = sorted(_missing_docstrings())
    assert not new, (
        "public names without a docstring (or a #: comment for constants):\n  " + "\n  ".join(new)
    )


def _entry(doc: str, name: str) -> str | None:
    """The numpydoc entry ``a, name, b : type`` of ``name`` with its indented description."""
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^(\s*)([\w*][\w*, ]*?)\s*(:.*)?$", line)
        if not m or name not in [n.strip().lstrip("*") for n in m.group(2).split(",")]:
            continue
        indent = len(m.group(1))
        block = [line]
        for nxt in lines[i + 1 :]:
            if nxt.strip() and len(nxt) - len(nxt.lstrip()) <= indent:
                break
            block.append(nxt)
        if m.group(3) or len(block) > 1:
            return "\n".join(block)
    return None


def _physical(name: str, annotation) -> bool:
    if "Quantity" in str(annotation):  # a Brian2 quantity carries (and checks) its unit
        return False
    return bool(UNIT_SUFFIX.search(name)) or name in PHYSICAL_NAMES or "v_th" in name


def _unit_offenders() -> set[str]:
    _, objects = _public_objects()
    offenders = set()
    for key, obj, _home, _ in objects:
        target = inspect.unwrap(obj) if callable(obj) else obj
        checks = []  # (qualified name, docstring, [(parameter, annotation)])
        if inspect.isclass(target):
            doc = inspect.getdoc(target) or ""
            if dataclasses.is_dataclass(target):
                checks.append((key, doc, [(f.name, f.type) for f in dataclasses.fields(target)]))
            elif "__init__" in vars(target):
                init = vars(target)["__init__"]
                params = list(inspect.signature(init).parameters.values())[1:]
                checks.append(
                    (
                        key,
                        doc + "\n" + (inspect.getdoc(init) or ""),
                        [(p.name, p.annotation) for p in params],
                    )
                )
            for name, f in _members(target):
                params = list(inspect.signature(f).parameters.values())
                checks.append(
                    (
                        f"{key}.{name}",
                        inspect.getdoc(f) or "",
                        [(p.name, p.annotation) for p in params],
                    )
                )
        elif inspect.isroutine(target):
            params = inspect.signature(target).parameters.values()
            checks.append(
                (key, inspect.getdoc(target) or "", [(p.name, p.annotation) for p in params])
            )
        for qual, doc, params in checks:
            for name, annotation in params:
                if not _physical(name, annotation):
                    continue
                entry = _entry(doc, name)
                if entry is not None:
                    ok = bool(UNIT.search(entry))
                else:  # no numpydoc entry: a one-line docstring must still give the unit
                    ok = bool(UNIT.search(doc))
                if not ok:
                    offenders.add(f"{qual}({name})")
    return offenders


def test_physical_arguments_state_their_unit():
    """Each physical argument or field (``*_m``, ``*_ms``, ``alpha``, ``v_th``, ...) has a unit in its docstring."""
    new = sorted(_unit_offenders())
    assert not new, "physical arguments whose docstring gives no unit:\n  " + "\n  ".join(new)


# -- the build ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def built_docs(tmp_path_factory):
    out = tmp_path_factory.mktemp("docs_html")
    cmd = [
        sys.executable,
        "-m",
        "sphinx",
        "-n",
        "-W",
        "--keep-going",
        "-q",
        "-b",
        "html",
        "-d",
        str(out / ".doctrees"),
        str(DOCS),
        str(out),
    ]
    # The tutorials without their outputs: tests/test_notebooks.py builds the site with
    # them executed.
    env = {**os.environ, "CX_BODYSIZE_DOCS_EXECUTE": "off"}
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, check=False)
    assert r.returncode == 0, f"docs build failed or warned:\n{r.stdout}\n{r.stderr}"
    return out


def test_docs_build_without_warnings(built_docs):
    for page in (
        "index",
        "getting_started",
        "model",
        "robot",
        "fly",
        "reproduction",
        "contributing",
        "api",
        "api_internals",
        "api/cx_bodysize.pb",
        "api/cx_bodysize.pb.ParallaxNetwork",
        "tutorials/index",
        "gallery/index",
    ):
        assert (built_docs / f"{page}.html").is_file(), f"{page}.md is not in the build"


def _main(html: str) -> str:
    """The page's own content, without the sidebar that links every page of the site."""
    start = html.index("<article")
    return html[start : html.index("</article>", start)]


def _api_pages(built_docs, index: str) -> list[Path]:
    """The pages of the modules that an API index page lists, and of their main classes."""
    api = built_docs / "api"
    modules = re.findall(
        r'href="api/([\w.]+)\.html"', _main((built_docs / index).read_text("utf-8"))
    )
    pages = []
    for modname in dict.fromkeys(modules):
        page = api / f"{modname}.html"
        assert page.is_file(), f"{index} links to a missing page {page.name}"
        pages.append(page)
        classes = re.findall(r'href="([\w.]+)\.html#', _main(page.read_text("utf-8")))
        pages += [
            api / f"{c}.html"
            for c in dict.fromkeys(classes)
            if c.startswith(modname + ".") and (api / f"{c}.html").is_file()
        ]
    return pages


def _documented(pages) -> set[str]:
    ids = set()
    for page in pages:
        html = page.read_text(encoding="utf-8")
        ids |= set(re.findall(r'<dt class="sig sig-object py" id="([^"]+)"', html))
    return ids


def test_api_reference_documents_every_public_name(built_docs):
    """Every public name is in the public part or, for the internals, in their own part:
    the pages of the modules that ``api.md`` and ``api_internals.md`` list."""
    documented = _documented(
        _api_pages(built_docs, "api.html") + _api_pages(built_docs, "api_internals.html")
    )
    _, objects = _public_objects()
    missing = sorted(
        key
        for key, obj, _home, attr_doc in objects
        if key not in documented and (inspect.getdoc(obj) if callable(obj) else attr_doc)
    )
    assert not missing, "public names missing from the API reference: " + ", ".join(missing)


def test_the_public_api_page_leaves_the_internals_out(built_docs):
    public = _documented(_api_pages(built_docs, "api.html"))
    internals = _documented(_api_pages(built_docs, "api_internals.html"))
    for name in ("cx_bodysize.engine.batching.plan_chunks", "cx_bodysize.cli.build_parser"):
        assert name in internals and name not in public, name
    assert "cx_bodysize.model.BodySizeModel" in public


def test_a_page_per_module_and_per_main_class(built_docs):
    """The API reference is not one page: each module has its own, and a main class too."""
    pages = _api_pages(built_docs, "api.html")
    names = {p.stem for p in pages}
    for name in ("cx_bodysize.pb", "cx_bodysize.model", "robot_bridge.tasks.catch"):
        assert name in names, name
    for cls in (
        "cx_bodysize.pb.ParallaxNetwork",
        "cx_bodysize.model.BodySizeModel",
        "cx_bodysize.model.MultiOutputModel",
        "robot_bridge.scene.CatchScene",
        "robot_bridge.agent.BodySizeAgent",
        "robot_bridge.tasks.catch.CatchEnv",
        "robot_bridge.tasks.gap.GapEnv",
    ):
        assert cls in names, f"{cls} has no page of its own"
        assert f'id="{cls}"' in (built_docs / "api" / f"{cls}.html").read_text("utf-8"), cls
    largest = max(pages, key=lambda p: p.stat().st_size)
    assert largest.stat().st_size < 400_000, f"{largest.name} is {largest.stat().st_size} bytes"


def _signature(built_docs, page: str, name: str) -> str:
    html = (built_docs / "api" / f"{page}.html").read_text("utf-8")
    start = html.index(f'id="{name}"')
    return re.sub(r"<[^>]+>", "", html[start : html.index("</dt>", start)])


def test_signatures_show_defaults_as_written(built_docs):
    """``accuracy_grid(config=AccuracyConfig(), seed=0)``, not the default's expanded repr;
    a dataclass's defaults as short (``params=ParallaxParams()``, ``neuron=class_2``)."""
    signature = _signature(built_docs, "cx_bodysize.accuracy", "cx_bodysize.accuracy.accuracy_grid")
    assert "AccuracyConfig()" in signature, signature
    assert "n=240" not in signature and "IzhikevichParams" not in signature, signature
    signature = _signature(
        built_docs, "cx_bodysize.accuracy", "cx_bodysize.accuracy.AccuracyConfig"
    )
    assert "params=ParallaxParams()" in signature and "gain_step" not in signature, signature
    signature = _signature(built_docs, "cx_bodysize.pb", "cx_bodysize.pb.ParallaxParams")
    assert "neuron=class_2" in signature and "v_peak_mV" not in signature, signature


def test_every_page_is_once_in_the_sidebar(built_docs):
    """No page listed twice in the navigation (a hidden ``:glob:`` toctree did that)."""
    html = (built_docs / "index.html").read_text("utf-8")
    start = html.index('class="sidebar-tree"')
    tree = html[start : html.index("</div>", start)]
    links = re.findall(r'<a class="reference internal" href="([^"#]+)"', tree)
    repeated = sorted({link for link in links if links.count(link) > 1})
    assert links and not repeated, f"in the sidebar more than once: {repeated}"
    for page in ("getting_started.html", "api.html", "gallery/index.html", "tutorials/index.html"):
        assert page in links, page


def test_index_example_runs():
    code = re.findall(
        r"```python\n(.*?)```", (DOCS / "index.md").read_text(encoding="utf-8"), flags=re.S
    )[0]
    namespace: dict = {}
    exec(compile(code, "docs/index.md", "exec"), namespace)
    est = namespace["est"]
    assert abs(est.k - est.k_eq1) <= 0.1


# -- the parameter table --------------------------------------------------------------------
def _table(markdown: str, heading: str) -> list[list[str]]:
    section = markdown.split(heading, 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    return [[c.strip() for c in row.strip("|").split("|")] for row in rows[2:]]


def _resolve(expr: str):
    """``pkg.module.Class.field``, ``...["key"]``, ``pkg.module.Class(argument)`` or
    ``pkg.module.Class().table.field`` (a default instance's nested field)."""
    if "()." in expr:
        cls, attrs = expr.split("().", 1)
        obj = _resolve(cls)()
        for attr in attrs.split("."):
            obj = getattr(obj, attr)
        return obj
    m = re.fullmatch(r"([\w.]+)(\(\w+\)|(?:\[\"\w+\"\])*)", expr)
    assert m, f"cannot read {expr!r}"
    dotted, rest = m.groups()
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        break
    if rest.startswith("("):
        return inspect.signature(obj).parameters[rest[1:-1]].default
    for key in re.findall(r"\[\"(\w+)\"\]", rest):
        obj = obj[key]
    return obj


def test_parameter_table_covers_the_papers_numbers_and_matches_the_code():
    rows = _table((DOCS / "model.md").read_text(encoding="utf-8"), "## Parameters:")
    symbols = " | ".join(r[0] for r in rows)
    for needed in (
        "N",
        "G_i",
        "W_exc",
        "W_inh",
        "-3",
        "g_A",
        "initial V_th",
        "Delta V_th",
        "tool length",
        "reach",
    ):
        assert re.search(rf"(^|\| ){re.escape(needed)}", symbols) or needed in symbols, (
            f"no row for {needed}"
        )
    checked = 0
    for symbol, _paper, ours, _unit, _name, where in rows:
        expr = where.strip("`").split("`")[0]
        value = _resolve(expr)
        if callable(value) and not isinstance(value, property):
            continue  # measured by running the code (e.g. the true reach)
        if isinstance(value, property):
            value = value.fget(_resolve(expr.rsplit(".", 1)[0])())
        try:
            number = float(ours)
        except ValueError:
            assert getattr(value, "name", None) == ours.strip("`"), (
                f"{symbol}: {where} is {value!r}, table says {ours}"
            )
        else:
            assert math.isclose(float(value), number), (
                f"{symbol}: {where} is {value!r}, table says {ours}"
            )
        checked += 1
    assert checked >= 15


# -- the generated result pages ---------------------------------------------------------------
def test_result_pages_are_what_their_generator_writes_from_a_fresh_run():
    """docs/reproduction.md, fly.md and central_complex.md are generated by docs/generate.py
    from ``results/`` (``cx-bodysize reproduce --out results``, which CI runs before the
    tests) and the sweep tables in docs/data/. Without a run this fails: it does not skip."""
    from conftest import load_script

    generate = load_script("docs/generate.py", "docs_generate")
    results = ROOT / "results"
    assert (results / "catch_tool" / "summary.json").is_file(), (
        "no results/: run `cx-bodysize reproduce --out results` (the README's first command) first"
    )
    seed = json.loads((results / "catch_tool" / "summary.json").read_text())["seed"]
    assert seed == 0, f"results/ holds a seed-{seed} run; the pages are of seed 0"
    pages = generate.render(results)
    for name, text in pages.items():
        committed = (DOCS / name).read_text(encoding="utf-8")
        assert committed == text, (
            f"docs/{name} differs from what `python docs/generate.py` writes from results/ and docs/data/: "
            "regenerate it (and rerun the sweeps of sweeps/ if the model changed)"
        )


def test_the_distances_typed_beside_the_code_are_measured():
    """docs/model.md and the docstrings of ``LoopParams`` and ``network_angles`` quote, rounded,
    distances that docs/robot.md's generated "Measured" section measures on noise-free scenes
    (``robot_bridge.experiments.catch_report``: ``distance_at_px``, ``sign_flip_m``). A
    change of the camera, the postures or the loop's image-size settings that moves one makes
    this fail until the prose is read again (the sign change was typed as 13 cm; it is at 16)."""
    import pandas as pd

    from cx_bodysize.model import DEFAULT_PB_PARAMS as pb
    from cx_bodysize.output import DecisionParams
    from cx_bodysize.pages import k_per_mV
    from robot_bridge.experiments.catch_report import robot_figures, sign_flip_m
    from robot_bridge.tasks.base import network_angles
    from robot_bridge.tasks.catch import LoopParams

    rf = robot_figures()
    model = " ".join((DOCS / "model.md").read_text(encoding="utf-8").split())
    loop = " ".join(inspect.getdoc(LoopParams).split())
    flips = {round(100 * sign_flip_m(tool)) for tool in (0.0, 0.12)}
    assert len(flips) == 1, flips
    flip = f"nearer than about {flips.pop()} cm"
    assert flip in model and flip in " ".join(inspect.getdoc(network_angles).split()), flip
    near = f"nearer than about {rf['near_ball_m']:.1f} m"
    assert near in model and near in loop, near
    past = "just past" if rf["min_ball_k"] > pb.k_max else "not past"
    far = f"about {rf['min_ball_m']:.2f} m from the toes"
    for text in (model, loop):
        assert far in text and f"{past} the network's k_max = {pb.k_max:g}" in text, far
    plain = pb.gain_step * (pb.n - 1) / DecisionParams().g_D
    assert f"= {plain:.2f} in k per mV" in model
    slope = k_per_mV(pd.read_csv(DOCS / "data" / "vth_boundary.csv"))
    assert f"measured, by about {slope:.0f} (below)" in model


def test_the_sweep_speed_figures_are_those_of_the_committed_benchmark():
    """docs/performance.md's sweep table is benchmarks/results/sweep.json, rounded as printed."""
    import json

    figures = json.loads((ROOT / "benchmarks" / "results" / "sweep.json").read_text())
    page = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    one, two = figures["one_worker"], figures["two_workers"]
    expected = [
        f"| wall time, 1 worker | {one['wall_s']:.1f} s |",
        f"| wall time, 2 workers | {two['wall_s']:.1f} s |",
        f"| speed-up, 2 workers | {figures['speedup_2_workers']:.2f}x |",
        f"| scheduling overhead per task | {figures['overhead_per_task_s']:.3f} s, "
        f"{100 * figures['overhead_fraction_of_task']:.1f}% of a task ({one['task_s_mean']:.1f} s) |",
        f"({one['tasks']} catch tasks",
    ]
    for text in expected:
        assert text in page, f"docs/performance.md does not say {text!r}"


def test_the_note_on_the_first_run_ratio_is_of_the_committed_benchmark():
    """The paragraph below docs/performance.md's generated table quotes that run's figures
    by hand: a benchmark run that regenerates the table makes this fail until the
    paragraph is read again."""
    import json

    fig = json.loads((ROOT / "benchmarks" / "results" / "bench.json").read_text())
    page = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    start = page.index("**Read the first-run ratio with care.**")
    note = " ".join(page[start : page.index("\n\n", start)].split())
    quoted = {
        f"In the run above ({fig['bench_wall_s']:,.0f} s)",
        f"the first run took {fig['first_reproduce_s']:.0f} s",
        f"{fig['reproduce_s']:.0f} s (`reproduce_s`",
        f"{fig['second_reproduce_s']:.0f} s (the new home folder's second run",
        f"{fig['first_reproduce_ratio']:.2f}x",
    }
    assert all(q in note for q in quoted), [q for q in quoted if q not in note]


def test_the_floor_paragraph_quotes_the_committed_benchmark():
    """docs/performance.md's paragraph on the floor quotes the floor and our fraction of it
    from the committed run by hand: a benchmark run that changes them makes this fail until
    the paragraph is read again."""
    import json

    fig = json.loads((ROOT / "benchmarks" / "results" / "bench.json").read_text())
    page = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    start = page.index("**The floor** (`benchmarks/floor.c`")
    text = " ".join(page[start : page.index("\n\n", start)].split())
    quoted = {
        f"this floor did {fig['batch_floor_decisions_per_s']:,.0f} decisions a second",
        f"ours is at {fig['batch_fraction_of_floor']:.2f} of it",
    }
    assert all(q in text for q in quoted), [q for q in quoted if q not in text]
    assert "50,000" not in text, "the second step's target of 50,000/s is no longer the target"


def test_the_performance_table_is_the_committed_benchmark():
    """docs/performance.md's figures are benchmarks/results/bench.json, rendered by
    benchmarks/report.py (regenerate with `python benchmarks/report.py`)."""
    from conftest import load_script

    report = load_script("benchmarks/report.py", "bench_report")
    figures = ROOT / "benchmarks" / "results" / "bench.json"
    assert figures.is_file(), "benchmarks/results/bench.json is missing: run benchmarks/bench.py"
    page = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    assert page == report.write(figures), (
        "docs/performance.md differs from `python benchmarks/report.py`: regenerate it"
    )


def test_the_fly_pages_protocol_is_the_configs():
    """docs/fly.md's typed prose quotes the test protocol (gaps, flies, approaches) and the
    network's k range; they are the defaults of ``GapConfig`` and ``DEFAULT_PB_PARAMS``. A
    changed default that the page still quotes (or a figure typed wrong) fails here."""
    import numpy as np

    from cx_bodysize.fly import GapConfig
    from cx_bodysize.model import DEFAULT_PB_PARAMS as pb

    c = GapConfig()
    steps = np.round(np.diff(c.gaps_mm), 9)
    assert len(set(steps)) == 1, "the gaps are no longer evenly spaced: reword docs/fly.md"
    page = " ".join((DOCS / "fly.md").read_text(encoding="utf-8").split())
    for quoted in (
        f"Gaps of {c.gaps_mm[0]:.1f}-{c.gaps_mm[-1]:.1f} mm in {steps[0]:g} mm steps",
        f"{c.flies} flies per condition",
        f"{c.test_trials} approaches per fly and gap",
        f"the network's k range ({pb.gains[0]:g}-{pb.k_max:g})",
    ):
        assert quoted in page, f"docs/fly.md does not say {quoted!r}"


def test_the_closed_loops_typed_settings_are_the_codes():
    """docs/model.md's "Closed loop" and exploration prose quote the loop's settings by hand
    (steps, their length in cm, frames per look, the exploration probability); they are the
    defaults of ``LoopParams``, ``CatchConfig`` and the default body's step length. A changed
    default that the page still quotes fails here."""
    from robot_bridge.bodies import default_body
    from robot_bridge.tasks.catch import CatchConfig, LoopParams

    words = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven"}
    loop, config = LoopParams(), CatchConfig()
    step_cm = 100 * default_body().behaviour.step_length_m
    page = " ".join((DOCS / "model.md").read_text(encoding="utf-8").split())
    for quoted in (
        f"image is smaller than {loop.min_ball_px:g} px",
        f"it approaches {words[loop.far_approach_steps]} steps without a decision",
        f"approach {words[loop.give_up_steps]} steps ({loop.give_up_steps * step_cm:g} cm) while "
        "the ball looks far",
        f"{words[loop.near_give_up_steps]} step ({loop.near_give_up_steps * step_cm:g} cm) while "
        "it looks near",
        f"the robot decides every {loop.near_give_up_steps * step_cm:g} cm",
        f"the mean of {config.frames_per_look} camera frames",
        f"`explore_prob` = {config.plasticity.explore_prob:g}",
    ):
        assert quoted in page, f"docs/model.md does not say {quoted!r}"


def test_the_memory_figures_are_the_benchmarks():
    """docs/performance.md's "Memory" quotes ``benchmarks/results/bench.json``: catches a
    figure typed by hand or left from another run."""
    bench = json.loads((ROOT / "benchmarks" / "results" / "bench.json").read_text())
    page = (DOCS / "performance.md").read_text(encoding="utf-8")
    section = " ".join(page.split("## Memory", 1)[1].split("## Sweeps on Dask", 1)[0].split())
    python = bench["peak_memory_python"]
    assert sorted(python, key=int) == ["1000", "10000", "100000"], python
    peaks = [f"{python[size]:.0f} MB at {int(size):,}" for size in ("1000", "10000")]
    quoted = f"was {peaks[0]}, {peaks[1]} and {python['100000']:.0f} MB at 100,000 estimates"
    assert quoted in section, quoted
    assert f"peaked at {bench['binary_peak_mb']:.1f} MB" in section
    assert f"{bench['peak_memory_mb']:.0f} MB in all" in section


def test_the_performance_prose_quotes_no_figure_of_an_earlier_run():
    """Outside its generated blocks and the paragraphs that tests above hold to a committed
    JSON, docs/performance.md's "Engines", "What makes a decision cheap", "Cost against N"
    and "Where the time goes" quote no measured figure (a time, a ratio, a share, a size):
    such a figure, typed from one run of earlier code, cannot be compared with a fresh run
    and drifts silently (issue 30). Catches a figure pasted into the prose; parameters of
    the model (dt, the window, a physics step) are named below."""
    import re

    page = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    page = re.sub(r"<!-- (\w+):start -->.*?<!-- \1:end -->", "", page, flags=re.S)
    sections = re.split(r"^(## .*)$", page, flags=re.M)
    checked = (
        "## Engines",
        "## What makes a decision cheap",
        "## Cost against N",
        "## Where the time goes",
    )
    parameters = {"2 ms", "0.1 ms", "100 ms", "0.2 ms", "75 ms", "4 mV", "1 cm"}
    figure = re.compile(r"\d[\d,.]*\s?(?:s|ms|us|µs|x|×|%|MB|GB|kB|mV|cm|mm)\b(?!\s\d)")
    found = []
    for title, body in zip(sections[1::2], sections[2::2], strict=True):
        if title.startswith(checked):
            found += [(title, m) for m in figure.findall(body) if m.strip() not in parameters]
    assert not found, f"docs/performance.md quotes figures no command regenerates: {found}"
