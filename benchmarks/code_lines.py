"""Lines of Python files by kind: code, documentation (docstrings and comments), blank.

    python benchmarks/code_lines.py robot_bridge/experiments/*.py robot_bridge/loop.py

The figures of issue 27 ("one agent, one loop") count the lines of the experiments; this
says how many of them are code. A docstring is the string that opens a module, class or
function (its empty lines are blank); every other line that is not blank and not a comment
is code.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path


def count(path: Path) -> dict[str, int]:
    """``lines``, ``code``, ``docs`` and ``blank`` of the file at ``path``."""
    text = path.read_text(encoding="utf-8")
    docs: set[int] = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            first = node.body[0] if node.body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                if isinstance(first.value.value, str):
                    docs.update(range(first.lineno, first.end_lineno + 1))
    out = {"lines": 0, "code": 0, "docs": 0, "blank": 0}
    for number, line in enumerate(text.splitlines(), 1):
        out["lines"] += 1
        stripped = line.strip()
        kind = (
            "blank" if not stripped else "docs" if number in docs or stripped[0] == "#" else "code"
        )
        out[kind] += 1
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    args = ap.parse_args(argv)
    total = {"lines": 0, "code": 0, "docs": 0, "blank": 0}
    for path in args.files:
        for key, n in count(path).items():
            total[key] += n
    print(", ".join(f"{key} {n:,}" for key, n in total.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
