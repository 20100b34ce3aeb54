"""How the generated documentation pages print numbers and tables.

The formatting every report module shares (:mod:`cx_bodysize.pages` says what a report
module is): plain functions of plain values, with ``"-"`` for a figure that is missing
(None) or not finite. No pandas and no matplotlib, so that any module may use them.
"""

from __future__ import annotations

import math

__all__ = ["f1", "f2", "f3", "pct", "pct1", "seeds_of", "table"]


def f1(x) -> str:
    """``x`` to one decimal (``"0.5"``), or ``"-"``."""
    return "-" if x is None or not math.isfinite(x) else f"{x:.1f}"


def f2(x) -> str:
    """``x`` to two decimals (``"0.50"``), or ``"-"``."""
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.2f}"


def f3(x) -> str:
    """``x`` to three decimals (``"0.500"``), or ``"-"``."""
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3f}"


def pct(x) -> str:
    """A fraction as a whole percentage (``0.5``: ``"50%"``), or ``"-"``."""
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.0f}%"


def pct1(x) -> str:
    """A fraction as a percentage to one decimal (``0.5``: ``"50.0%"``), or ``"-"``."""
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"


def seeds_of(t) -> str:
    """The seeds of a table (its ``seed`` column): ``"100-119"`` for a run of them, else
    listed (``"1, 3, 7"``)."""
    s = sorted(set(int(v) for v in t["seed"]))
    return f"{s[0]}-{s[-1]}" if s == list(range(s[0], s[-1] + 1)) else ", ".join(map(str, s))


def table(header: list[str], rows: list[list]) -> list[str]:
    """A Markdown table: its lines, the header's first."""
    out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out
