"""The precompiled header of compiled builds (cx_bodysize.engine.buildtime)."""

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
    assert compiled._read_manifest(build / "manifest.json")["precompiled_header"] is True
    assert (build / "cx_pch.h").is_file() and not (build / "cx_pch.h.gch").exists()
    compiled.CompiledRunner.close_all()
