"""Shorter compiled builds: one precompiled header for every translation unit of a build.

A standalone build compiles some 35 C++ files, each of which parses the same headers
(``objects.h`` with Brian2's containers and the standard library) before its own few
lines, which took most of a code object's compile. :func:`precompiled_header` makes the
build parse them once. The generated ``makefile`` compiles ``cx_pch.h`` (the headers every
code object includes, in Brian2's order) into ``cx_pch.h.gch`` first and gives every file
``-include cx_pch.h``. Every header is include-guarded, so the code each file compiles is
the same; GCC uses the precompiled form only when the flags match, and parses the header
otherwise. The precompiled form (tens of MB) is deleted once the build is compiled
(:func:`drop_precompiled_header`). ``benchmarks/bench.py`` measures a first build with
and without it (``first_build_s``, ``first_build_no_pch_s``); ``CX_BODYSIZE_PCH=0``
turns it off.

A build is compiled once, in a new folder, and never again (a damaged one is built anew in
another), so :func:`one_shot_makefile` drops what only an incremental build needs: the
serial ``g++ -MM`` pass over every source that writes ``make.deps`` (some 2 s a build
here). It also lists the largest sources first, which changes the order of the compiles
only where make's jobs are limited (``CX_BODYSIZE_BUILD_JOBS``; Brian2's own ``-j`` starts
them all at once); no gain from that was measured. The commands that compile and link are
Brian2's, unchanged.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

__all__ = ["PCH", "precompiled_header", "drop_precompiled_header", "one_shot_makefile"]

#: The precompiled header's name in a build folder.
PCH = "cx_pch.h"


def precompiled_header(directory: Path) -> bool:
    """Make the build in ``directory`` use one precompiled header; False (untouched) if the
    makefile or the code objects do not have the expected shape."""
    directory = Path(directory)
    if os.environ.get("CX_BODYSIZE_PCH", "1").strip() == "0":
        return False
    makefile = directory / "makefile"
    sources = sorted((directory / "code_objects").glob("*.cpp"))
    if not makefile.is_file() or not sources:
        return False
    # The includes every code object starts with, after its own header: Brian2's objects
    # and support headers and the standard library.
    common: list[str] | None = None
    for src in sources:
        includes = [
            line.strip()
            for line in src.read_text().splitlines()
            if line.startswith("#include") and "code_objects/" not in line
        ]
        common = includes if common is None else [i for i in common if i in includes]
    if not common or '#include "objects.h"' not in common:
        return False
    text = makefile.read_text()
    flags = re.search(r"^CXXFLAGS = (.*)$", text, flags=re.M)
    objs = re.search(r"^OBJS := .*$", text, flags=re.M)
    if flags is None or objs is None or " -c " not in f" {flags.group(1)} ":
        return False
    (directory / PCH).write_text("\n".join(common) + "\n")
    pch_flags = flags.group(1).replace("-c ", "", 1)
    text = text.replace(flags.group(0), f"CXXFLAGS = {flags.group(1)} -include {PCH}", 1)
    rule = (
        f"\nPCHFLAGS = {pch_flags}\n"
        f"{PCH}.gch: {PCH} makefile\n"
        f"\t$(CXX) $(PCHFLAGS) -x c++-header {PCH} -o {PCH}.gch\n"
        f"$(OBJS) make.deps: {PCH}.gch\n"
    )
    text = text.rstrip("\n") + "\n" + rule  # at the end: ``all`` stays the default goal
    makefile.write_text(text)
    return True


def drop_precompiled_header(directory: Path) -> None:
    """Delete the precompiled form of the header (only the compile needs it)."""
    (Path(directory) / f"{PCH}.gch").unlink(missing_ok=True)


#: Brian2's rule that writes the header dependencies of every source, one file after another.
_DEPS_RULE = "make.deps: $(SRCS) $(H_SRCS)\n\t$(CXX) $(CXXFLAGS) -MM $(SRCS) > make.deps\n"
_PROGRAM_RULE = "$(PROGRAM): $(OBJS) $(DEPS) makefile\n"


def one_shot_makefile(directory: Path) -> bool:
    """Make the build in ``directory`` skip the dependency scan and compile its largest
    sources first; False (untouched) if the makefile does not have Brian2's rules.

    The program's link line still names ``$(OBJS)`` in Brian2's order; only the order in
    which make starts the compiles changes, by the size of each source (``objects.cpp``,
    which sets up every array, is the longest compile).
    """
    directory = Path(directory)
    makefile = directory / "makefile"
    if not makefile.is_file():
        return False
    text = makefile.read_text()
    srcs = re.search(r"^SRCS = (.*)$", text, flags=re.M)
    if _DEPS_RULE not in text or _PROGRAM_RULE not in text or srcs is None:
        return False
    sources = srcs.group(1).split()
    if not sources or not all((directory / s).is_file() for s in sources):
        return False
    largest = sorted(sources, key=lambda s: -(directory / s).stat().st_size)[:4]
    objects = " ".join(re.sub(r"\.cpp$|\.c$", ".o", s) for s in largest)
    text = text.replace(_DEPS_RULE, "make.deps:\n\t: > make.deps\n", 1)
    text = text.replace(_PROGRAM_RULE, f"$(PROGRAM): {objects} $(OBJS) $(DEPS) makefile\n", 1)
    makefile.write_text(text)
    return True
