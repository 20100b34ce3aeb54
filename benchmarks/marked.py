"""A page's generated block between two HTML comments, read and rewritten by the benchmark
scripts that write their tables into docs/ (``--write``)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple


class Block(NamedTuple):
    """The block of the file ``page`` from ``<!-- NAME:start -->`` to ``<!-- NAME:end -->``
    (:func:`block` makes one by its name)."""

    page: Path
    start: str
    end: str

    def of(self, text: str) -> list[str]:
        """The block of ``text`` (a page's text), both markers included, as lines."""
        return page_block(text, self.start, self.end)

    def write(self, lines: list[str]) -> None:
        """Replace the block of the file ``page`` with ``lines``."""
        write_block(lines, self.page, self.start, self.end)


def block(page: Path, name: str) -> Block:
    """The block named ``name`` of the file ``page``."""
    return Block(page, f"<!-- {name}:start -->", f"<!-- {name}:end -->")


def page_block(page: str, start: str, end: str) -> list[str]:
    """The block of ``page`` (a page's text) from the ``start`` marker to the ``end`` marker,
    both included, as lines."""
    i, j = page.index(start), page.index(end) + len(end)
    return page[i:j].split("\n")


def write_block(lines: list[str], page: Path, start: str, end: str) -> None:
    """Replace the block of the file ``page`` between the markers with ``lines``."""
    text = page.read_text(encoding="utf-8")
    i, j = text.index(start), text.index(end) + len(end)
    page.write_text(text[:i] + "\n".join(lines) + text[j:], encoding="utf-8")
