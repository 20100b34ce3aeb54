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
"""

from __future__ import annotations

import os
import re
from pathlib import Path

__all__ = ["PCH", "precompiled_header", "drop_precompiled_header"]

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
