"""Shorter compiled builds (cx_bodysize.engine.buildtime): the precompiled header, and a
makefile for a build made once."""

from __future__ import annotations

import pytest

from cx_bodysize.engine import buildtime, compiled, select
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

MAKEFILE = """PROGRAM = main
SRCS = code_objects/a.cpp main.cpp
OBJS = ${SRCS:.cpp=.o}
OBJS := ${OBJS:.c=.o}
OPTIMISATIONS = -w -O3
CXXFLAGS = -c -Wno-write-strings $(OPTIMISATIONS) -I.
all: $(PROGRAM)
"""
CODE_OBJECT = (
    '#include "code_objects/a.h"\n#include "objects.h"\n#include<cmath>\nvoid _run_a() {}\n'
)


def _folder(tmp_path, makefile=MAKEFILE, code=CODE_OBJECT):
    (tmp_path / "code_objects").mkdir()
    (tmp_path / "code_objects" / "a.cpp").write_text(code)
    (tmp_path / "makefile").write_text(makefile)
    return tmp_path


def test_the_makefile_builds_the_header_first_and_keeps_its_default_goal(tmp_path):
    folder = _folder(tmp_path)
    assert buildtime.precompiled_header(folder)
    assert (folder / "cx_pch.h").read_text() == '#include "objects.h"\n#include<cmath>\n'
    text = (folder / "makefile").read_text()
    assert "CXXFLAGS = -c -Wno-write-strings $(OPTIMISATIONS) -I. -include cx_pch.h" in text
    assert "$(OBJS) make.deps: cx_pch.h.gch" in text
    targets = [line.split(":")[0] for line in text.splitlines() if ":" in line and "=" not in line]
    assert targets[0] == "all"


@pytest.mark.parametrize(
    "makefile, code",
    [
        (MAKEFILE.replace("CXXFLAGS", "CFLAGS"), CODE_OBJECT),
        (MAKEFILE, CODE_OBJECT.replace('#include "objects.h"\n', "")),
    ],
    ids=["no CXXFLAGS", "no objects.h"],
)
def test_an_unexpected_build_is_left_as_it_is(tmp_path, makefile, code):
    folder = _folder(tmp_path, makefile, code)
    assert not buildtime.precompiled_header(folder)
    assert (folder / "makefile").read_text() == makefile
    assert not (folder / "cx_pch.h").exists()


@pytest.mark.skipif(not select.compiler_available(), reason="no C++ compiler or make")
def test_a_build_uses_the_header_and_does_not_keep_its_compiled_form(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})
    small = ParallaxParams(n=8, gain_step=0.5)
    winners = ParallaxNetwork(small, engine="standalone").run_batch([0.5, 0.9], [0.7, 1.2]).winner
    reference = ParallaxNetwork(small, engine="numpy").run_batch([0.5, 0.9], [0.7, 1.2]).winner
    assert (winners == reference).all()
    (build,) = compiled._builds(compiled.cache_dir())
    manifest = compiled._read_manifest(build / "manifest.json")
    assert manifest["precompiled_header"] is True and manifest["one_shot_makefile"] is True
    assert (build / "cx_pch.h").is_file() and not (build / "cx_pch.h.gch").exists()
    assert (build / "make.deps").read_text() == ""  # no dependency scan
    compiled.CompiledRunner.close_all()


#: The rules of Brian2 2.9's makefile that :func:`buildtime.one_shot_makefile` changes.
BRIAN_RULES = """PROGRAM = main
SRCS = code_objects/a.cpp main.cpp objects.cpp
OBJS = ${SRCS:.cpp=.o}
DEPS = make.deps

all: $(PROGRAM)

$(PROGRAM): $(OBJS) $(DEPS) makefile
\t$(CXX) $(OBJS) -o $(PROGRAM) $(LFLAGS)

make.deps: $(SRCS) $(H_SRCS)
\t$(CXX) $(CXXFLAGS) -MM $(SRCS) > make.deps
\t
ifneq ($(wildcard $(DEPS)), )
include $(DEPS)
endif
"""


def _sources(folder, sizes):
    (folder / "code_objects").mkdir()
    for name, size in sizes.items():
        (folder / name).write_text("x" * size)
    (folder / "makefile").write_text(BRIAN_RULES)
    return folder


def test_a_one_shot_makefile_scans_no_dependencies_and_starts_the_largest_compiles_first(
    tmp_path,
):
    folder = _sources(tmp_path, {"code_objects/a.cpp": 10, "main.cpp": 50, "objects.cpp": 900})
    assert buildtime.one_shot_makefile(folder)
    text = (folder / "makefile").read_text()
    assert "-MM" not in text and "make.deps:\n\t: > make.deps\n" in text
    assert "$(PROGRAM): objects.o main.o code_objects/a.o $(OBJS) $(DEPS) makefile\n" in text
    assert "\t$(CXX) $(OBJS) -o $(PROGRAM) $(LFLAGS)\n" in text  # the link order is Brian2's


@pytest.mark.parametrize(
    "change",
    [
        lambda t: t.replace("-MM", "-M"),
        lambda t: t.replace("$(PROGRAM): $(OBJS)", "$(PROGRAM): $(OTHER)"),
        lambda t: t.replace("SRCS = ", "SOURCES = "),
        lambda t: t.replace("objects.cpp", "missing.cpp"),
    ],
    ids=["another dependency rule", "another program rule", "no SRCS", "a missing source"],
)
def test_a_makefile_of_another_shape_is_not_made_one_shot(tmp_path, change):
    folder = _sources(tmp_path, {"code_objects/a.cpp": 10, "main.cpp": 50, "objects.cpp": 900})
    (folder / "makefile").write_text(change(BRIAN_RULES))
    before = (folder / "makefile").read_text()
    assert not buildtime.one_shot_makefile(folder)
    assert (folder / "makefile").read_text() == before
