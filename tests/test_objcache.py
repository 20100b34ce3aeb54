"""Compiled objects shared between builds (cx_bodysize.engine.objcache), on a build folder of
the shape Brian2 writes (a makefile with SRCS and the precompiled header's prerequisite),
compiled by make and the machine's g++."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from cx_bodysize.engine import objcache

pytestmark = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("g++") is None, reason="needs make and g++"
)

MAKEFILE = """PROGRAM = main
SRCS = main.cpp code_objects/a.cpp code_objects/b.cpp
OBJS = ${SRCS:.cpp=.o}
OPTIMISATIONS = -O1 -w
CXXFLAGS = -c $(OPTIMISATIONS) -I.   -include cx_pch.h

all: $(PROGRAM)

$(PROGRAM): $(OBJS) makefile
\t$(CXX) $(OBJS) -o $(PROGRAM)

%.o : %.cpp makefile
\t$(CXX) $(CXXFLAGS) $< -o $@

cx_pch.h.gch: cx_pch.h makefile
\t$(CXX) -O1 -w -I. -x c++-header cx_pch.h -o cx_pch.h.gch
$(OBJS) make.deps: cx_pch.h.gch
"""


def _build(folder: Path, a_value: int = 1, declarations: str = "") -> Path:
    (folder / "code_objects").mkdir(parents=True)
    (folder / "makefile").write_text(MAKEFILE)
    (folder / "cx_pch.h").write_text('#include "objects.h"\n#include <cstdio>\n')
    (folder / "objects.h").write_text("int a();\nint b();\n" + declarations)
    (folder / "code_objects" / "a.h").write_text(f"#define A_VALUE {a_value}\n")
    (folder / "code_objects" / "a.cpp").write_text(
        '#include "code_objects/a.h"\n#include "objects.h"\nint a() { return A_VALUE; }\n'
    )
    (folder / "code_objects" / "b.cpp").write_text('#include "objects.h"\nint b() { return 2; }\n')
    (folder / "main.cpp").write_text(
        '#include "objects.h"\nint main() { std::printf("%d", a() + b()); return 0; }\n'
    )
    return folder


def _make(folder: Path) -> list[str]:
    """make's commands (those it ran), and the program's output last."""
    done = subprocess.run(["make"], cwd=folder, capture_output=True, text=True, check=True)
    out = subprocess.run(["./main"], cwd=folder, capture_output=True, text=True, check=True)
    return [*done.stdout.splitlines(), out.stdout]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "objects"


def test_a_second_build_compiles_only_what_differs(tmp_path, cache):
    first = _build(tmp_path / "one")
    missing = objcache.prefill(first, "g++ test")
    assert sorted(missing) == ["code_objects/a.o", "code_objects/b.o", "main.o"]
    assert "$(OBJS) make.deps: | cx_pch.h.gch" in (first / "makefile").read_text()
    ran = _make(first)
    assert ran[-1] == "3" and sum(" -c " in line for line in ran) == 3
    assert objcache.store(first, missing) == 3
    assert len(list(cache.glob("*.o"))) == 3

    # The same sources: nothing compiled, not even the precompiled header.
    same = _build(tmp_path / "two")
    assert objcache.prefill(same, "g++ test") == {}
    ran = _make(same)
    assert ran[-1] == "3", ran
    assert not any(" -c " in line or "c++-header" in line for line in ran), ran

    # A header one source reads changed: that source alone is compiled, and the program is
    # the new one.
    other = _build(tmp_path / "three", a_value=5)
    missing = objcache.prefill(other, "g++ test")
    assert list(missing) == ["code_objects/a.o"]
    ran = _make(other)
    assert ran[-1] == "7" and sum(" -c " in line for line in ran) == 1, ran

    # Another compiler is another key.
    assert len(objcache.prefill(_build(tmp_path / "four"), "g++ other")) == 3


def test_declarations_a_unit_does_not_name_are_not_in_its_key(tmp_path, cache):
    """objects.h declares every array of a network: a declaration (or a comment) that a
    unit does not name leaves its key as it was, the type of one it names does not."""
    variable = "extern int used_by_b;\n"
    first = _build(tmp_path / "one", declarations=variable)
    (first / "code_objects" / "b.cpp").write_text(
        '#include "objects.h"\nint used_by_b = 4;\nint b() { return 2 + used_by_b; }\n'
    )
    missing = objcache.prefill(first, "g++ test")
    assert _make(first)[-1] == "7"
    objcache.store(first, missing)

    other = _build(tmp_path / "two", declarations=variable + "extern double *_array_other;\n// x\n")
    (other / "code_objects" / "b.cpp").write_text((first / "code_objects" / "b.cpp").read_text())
    assert objcache.prefill(other, "g++ test") == {}
    assert _make(other)[-1] == "7"

    # A unit that pastes tokens (##) may name what its text does not spell: objects.h whole.
    pasting = '#include "objects.h"\n#define V(x) used_##x\nint used_by_b = 4;\n'
    pasting += "int b() { return 2 + V(by_b); }\n"
    one = _build(tmp_path / "pasting_one", declarations=variable)
    (one / "code_objects" / "b.cpp").write_text(pasting)
    missing = objcache.prefill(one, "g++ test")
    assert _make(one)[-1] == "7"
    objcache.store(one, missing)
    two = _build(tmp_path / "pasting_two", declarations=variable + "extern double *_array_other;\n")
    (two / "code_objects" / "b.cpp").write_text(pasting)
    assert list(objcache.prefill(two, "g++ test")) == ["code_objects/b.o"]

    wider = _build(tmp_path / "three", declarations="extern long used_by_b;\n")
    (wider / "code_objects" / "b.cpp").write_text(
        '#include "objects.h"\nlong used_by_b = 4;\nint b() { return 2 + used_by_b; }\n'
    )
    assert list(objcache.prefill(wider, "g++ test")) == ["code_objects/b.o"]


def test_a_damaged_cached_object_is_compiled_again(tmp_path, cache):
    first = _build(tmp_path / "one")
    missing = objcache.prefill(first, "g++ test")
    _make(first)
    objcache.store(first, missing)
    damaged = next(p for p in cache.glob("*.o") if p.name.startswith(missing["main.o"]))
    damaged.write_bytes(damaged.read_bytes()[:10])
    again = _build(tmp_path / "two")
    assert list(objcache.prefill(again, "g++ test")) == ["main.o"]
    assert not damaged.exists()
    assert _make(again)[-1] == "3"


def test_the_folder_is_trimmed_to_its_limit(tmp_path):
    folder = tmp_path / "objects"
    folder.mkdir()
    for i in range(5):
        (folder / f"{i}-x.o").write_bytes(b"x" * 100)
    objcache._trim(folder, limit=250)
    assert sum(p.stat().st_size for p in folder.iterdir()) <= 250


def test_a_folder_without_sources_is_left_alone(tmp_path, cache):
    (tmp_path / "makefile").write_text("all:\n\ttrue\n")
    assert objcache.prefill(tmp_path, "g++") is None
    assert (tmp_path / "makefile").read_text() == "all:\n\ttrue\n"


def test_a_cache_that_cannot_be_used_costs_only_the_compiles(tmp_path, cache):
    """The object folder is a file here: nothing is found, nothing filed, no error, and the
    build is made as without the cache."""
    cache.parent.mkdir(parents=True)
    cache.write_text("not a folder")
    folder = _build(tmp_path / "one")
    missing = objcache.prefill(folder, "g++ test")
    assert len(missing) == 3
    assert _make(folder)[-1] == "3"
    assert objcache.store(folder, missing) == 0


def test_the_survey_counts_keys_and_objects(tmp_path, cache):
    """benchmarks/objcache_keys.py on two builds of the same sources and one of another:
    each object is counted, and no key stands for two objects."""
    from conftest import load_script

    survey = load_script("benchmarks/objcache_keys.py").survey
    builds = tmp_path / "builds"
    for name, value in (("one", 1), ("two", 1), ("three", 5)):
        folder = _build(builds / name, a_value=value)
        (folder / "manifest.json").write_text('{"env": {"compiler": "g++"}}')
        _make(folder)
    figures = survey(builds)
    assert figures["objects"] == 9
    assert figures["keys"] == 4  # a.o of a_value 1 and 5, b.o, main.o
    assert figures["distinct_objects"] == 4
    assert figures["keys_with_two_objects"] == 0


def test_a_build_for_another_cpu_has_another_key(monkeypatch):
    """Brian2 compiles with -march=native: the build key holds the CPU's features, so a home
    folder shared by machines of other CPUs never gives one machine another's build."""
    from cx_bodysize.engine import build

    spec = {"batch": 1}
    try:
        build._machine.cache_clear()
        here = build._key("cx_bodysize.pb:build_network", spec)[0]
        assert build._machine()["cpu"] == objcache.cpu_features()
        assert objcache.cpu_features() or not Path("/proc/cpuinfo").exists()
        monkeypatch.setattr(objcache, "cpu_features", lambda: "another cpu")
        build._machine.cache_clear()
        assert build._key("cx_bodysize.pb:build_network", spec)[0] != here
    finally:
        monkeypatch.undo()
        build._machine.cache_clear()
