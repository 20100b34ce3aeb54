"""The layering DESIGN promises, read from the code's own imports with ast.

* no import cycle among the modules of cx_bodysize and robot_bridge;
* the engine layer (``cx_bodysize.engine``) imports no circuit;
* no module of cx_bodysize, at any depth or indentation, imports robot_bridge or pymunk.

Function-level imports count; only ``if TYPE_CHECKING:`` blocks are left out. The same
checks run on a planted tree to show that they fail when they should.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cx_bodysize", "robot_bridge")
#: Modules of cx_bodysize that are circuits (or circuit parts): the engine must not import them.
CIRCUITS = ("pb", "output", "eb", "fb", "model", "cx", "fly", "plasticity", "neurons", "geometry")


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _raw_imports(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    out: set[str] = set()
    base = module.split(".") if is_package else module.split(".")[:-1]

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for e in child.orelse:
                    visit(e)
                continue
            if isinstance(child, ast.Import):
                out.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    parts = base[: len(base) - (child.level - 1)] if child.level > 1 else base
                    target = ".".join(parts + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                out.add(target)
                out.update(f"{target}.{a.name}" for a in child.names)
            visit(child)

    visit(tree)
    return out


def import_graph(root: Path, packages=PACKAGES) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(raw imports, internal edges) of every module of ``packages`` under ``root``."""
    files = [p for pkg in packages for p in (root / pkg).rglob("*.py")]
    modules = {_module_name(root, p): p for p in files}
    raw = {
        m: _raw_imports(ast.parse(p.read_text()), m, p.name == "__init__.py")
        for m, p in modules.items()
    }
    edges: dict[str, set[str]] = {}
    for m, targets in raw.items():
        out = set()
        for r in targets:
            parts = r.split(".")
            while parts and ".".join(parts) not in modules:
                parts = parts[:-1]
            if parts:
                t = ".".join(parts)
                # a package's own __init__ and a module's parent packages are not edges
                if t != m and not m.startswith(t + ".") and t not in packages:
                    out.add(t)
        edges[m] = out
    return raw, edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in edges:
        if v not in index:
            strong(v)
    return found


def problems(root: Path) -> list[str]:
    """Everything wrong with the layering of the tree at ``root``."""
    raw, edges = import_graph(root)
    out = []
    for m, targets in raw.items():
        if m.split(".")[0] == "cx_bodysize":
            body = sorted({r.split(".")[0] for r in targets} & {"robot_bridge", "pymunk"})
            if body:
                out.append(f"{m} imports the body: {', '.join(body)}")
    for m in edges:
        if m == "cx_bodysize.engine" or m.startswith("cx_bodysize.engine."):
            bad = sorted(t for t in edges[m] if t.split(".")[1:2] and t.split(".")[1] in CIRCUITS)
            if bad:
                out.append(f"engine module {m} imports circuits: {', '.join(bad)}")
    out += [f"import cycle: {' <-> '.join(c)}" for c in cycles(edges)]
    return out


def test_the_layering_holds():
    assert problems(ROOT) == []


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir(exist_ok=True)
        (tmp_path / pkg / "__init__.py").touch()
    return tmp_path


def test_a_planted_cycle_hidden_in_a_function_is_found(tmp_path):
    root = _plant(
        tmp_path,
        {
            "cx_bodysize/pb.py": "from cx_bodysize import output\n",
            "cx_bodysize/output.py": "def f():\n    if True:\n        from cx_bodysize.pb import x\n",
        },
    )
    assert problems(root) == ["import cycle: cx_bodysize.output <-> cx_bodysize.pb"]


def test_a_planted_engine_importing_a_circuit_and_a_brain_importing_the_body_are_found(tmp_path):
    root = _plant(
        tmp_path,
        {
            "cx_bodysize/engine/__init__.py": "",
            "cx_bodysize/engine/compiled.py": "def build():\n    from cx_bodysize.pb import build_network\n",
            "cx_bodysize/pb.py": "",
            "cx_bodysize/cli.py": "def main():\n    import robot_bridge.experiments\n",
            "robot_bridge/experiments.py": "import cx_bodysize.pb\n",
        },
    )
    found = problems(root)
    assert "engine module cx_bodysize.engine.compiled imports circuits: cx_bodysize.pb" in found
    assert "cx_bodysize.cli imports the body: robot_bridge" in found


def test_type_checking_imports_do_not_count(tmp_path):
    root = _plant(
        tmp_path,
        {
            "robot_bridge/behaviours.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from robot_bridge.scene import S\n",
            "robot_bridge/scene.py": "from robot_bridge import behaviours\n",
        },
    )
    assert problems(root) == []


@pytest.mark.parametrize(
    "module",
    [
        "cx_bodysize",
        "cx_bodysize.model",
        "cx_bodysize.experiment",
        "cx_bodysize.cli",
        "cx_bodysize.plotting",
        "cx_bodysize.accuracy",
    ],
)
def test_brain_modules_load_no_body(module):
    code = (
        f"import sys, {module};"
        "bad = [m for m in ('pymunk', 'robot_bridge') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr


def test_geometry_and_validation_do_not_load_brian2():
    code = "import sys, cx_bodysize.geometry, cx_bodysize.validation; sys.exit('brian2' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
