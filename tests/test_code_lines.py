"""benchmarks/code_lines.py, which gives issue 27's figures: each line of a file is counted
once, as code, documentation (docstrings and comments) or blank."""

from __future__ import annotations

from conftest import load_script


def test_each_line_is_counted_once_by_its_kind(tmp_path):
    lines = load_script("benchmarks/code_lines.py")
    path = tmp_path / "m.py"
    path.write_text(
        '"""A module.\n\nIts docstring."""\n'
        "\n"
        "# a comment\n"
        "X = 1\n"
        "\n"
        "def f():\n"
        '    """One line."""\n'
        '    return "not a docstring"\n'
    )
    # the empty line inside the docstring is blank
    assert lines.count(path) == {"lines": 10, "code": 3, "docs": 4, "blank": 3}
