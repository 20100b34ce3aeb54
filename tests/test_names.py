"""Every name the README and the docs mention resolves: imports in their code blocks, and
every dotted ``cx_bodysize.…`` or ``robot_bridge.…`` name in their text."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Names that are not Python objects: the entry-point group of experiments (setup.cfg).
NOT_OBJECTS = {"cx_bodysize.experiments"}
DOTTED = re.compile(r"\b((?:cx_bodysize|robot_bridge)(?:\.[A-Za-z_][A-Za-z_0-9]*)+)")


def _resolve(dotted: str) -> bool:
    """Whether ``dotted`` is a module, or an attribute path under the longest module."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def _imports(page: Path) -> list[tuple[str, str | None]]:
    out = []
    for block in re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
        for node in ast.walk(ast.parse(block)):
            if isinstance(node, ast.ImportFrom) and node.module:
                out += [(node.module, a.name) for a in node.names]
            elif isinstance(node, ast.Import):
                out += [(a.name, None) for a in node.names]
    return out


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_the_imports_of_a_page_work(page):
    bad = []
    for module, name in _imports(page):
        if module.split(".")[0] not in ("cx_bodysize", "robot_bridge"):
            continue
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            bad.append(f"import {module}: {exc}")
            continue
        if name is not None and not hasattr(mod, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ImportError:
                bad.append(f"from {module} import {name}")
    assert not bad, f"{page.name}: {bad}"


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_dotted_name_of_a_page_resolves(page):
    text = page.read_text(encoding="utf-8")
    names = sorted({m.rstrip(".") for m in DOTTED.findall(text)})
    bad = [n for n in names if n not in NOT_OBJECTS and not _resolve(n)]
    assert not bad, f"{page.name} names what does not exist: {bad}"


# -- printed values stated in a page ---------------------------------------------------------
PRINT_WITH_OUTPUT = re.compile(r"^print\(.*\)\s+#\s*(?P<out>.+)$")


def _blocks_with_stated_output():
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for block in re.findall(r"```python\n(.*?)```", text, flags=re.S):
            stated = [
                m.group("out").strip()
                for line in block.splitlines()
                if (m := PRINT_WITH_OUTPUT.match(line.strip()))
            ]
            if stated:
                yield pytest.param(block, stated, id=page.name)


@pytest.mark.parametrize(("code", "stated"), list(_blocks_with_stated_output()))
def test_a_page_states_what_its_example_prints(code, stated, tmp_path):
    """An example whose ``print(...)  # output`` comment gives its output prints exactly
    that (a page's number comes from the code beside it)."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=False
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[: len(stated)] == stated
