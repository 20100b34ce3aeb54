"""Compiled objects shared between builds: a translation unit is compiled once per machine.

A standalone build compiles some 35 C++ files, and many are those of an earlier build: the
Brian2 support code, the spike queues, and every file of a network shape built before
whose build key moved (a new version of this package changes every key). A build child
looks each of its translation units up before ``make`` runs (:func:`prefill`) and files
what it compiled after (:func:`store`), in ``objects`` beside the builds' folder
(``~/.cache/cx_bodysize/objects``).

An object's key is the sha256 of everything its compile reads but the system headers:
the toolchain (the build key's versions of Python, Brian2 and NumPy, the CPU's features,
:func:`cpu_features`, since the flags have ``-march=native``, and the compiler's
``--version`` line), the makefile's flags, the source, and every header it includes by
``#include "..."`` or ``-include``, followed through the headers they include, with their
names. A system header changes with the toolchain or the machine's libraries.
``objects.h``, which every code object includes, declares every array of its network, so
it differs between networks of other shapes (another batch, other output neurons) where
most objects do not: it goes into a unit's key without its comments and without the
declarations of variables the unit never names (``_declarations_named``), which put
nothing in an object. A cached object is written through a temporary file and a rename
and named by its own sha256 too, which a lookup checks: a damaged one is deleted and
compiled anew. The folder is kept under :data:`MAX_BYTES` (the objects used longest ago
go first).

Make sees a prefilled object newer than its source and the makefile, so it compiles only
the others; the precompiled header (:mod:`cx_bodysize.engine.buildtime`) becomes an
order-only prerequisite (made first if anything is compiled, never a reason to compile),
and is not made at all when every object was found. An object filed here is the one the
same compiler makes of the same text with the same flags (but for those declarations and
comments), so a build of prefilled objects is the build of before;
``benchmarks/objcache_keys.py`` checks a cache for a key that stands for two objects.
``CX_BODYSIZE_OBJECT_CACHE=0`` turns this off.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from cx_bodysize.engine.buildtime import PCH

__all__ = [
    "MAX_BYTES",
    "cache_folder",
    "cpu_features",
    "enabled",
    "prefill",
    "store",
    "toolchain",
]

#: The most the object folder may hold (bytes); the least recently used go first beyond it.
MAX_BYTES = 512 * 2**20
#: The precompiled header's prerequisite line (buildtime.precompiled_header writes it).
_PCH_LINE = re.compile(rf"^\$\(OBJS\) make\.deps: ({re.escape(PCH)}\.gch)$", re.M)
_INCLUDE = re.compile(r'^\s*#\s*include\s*"([^"]+)"', re.M)
#: A one-line declaration of a variable (no function, no initialiser) and its name.
_EXTERN = re.compile(r"^extern [^;{}()=]*?\b(\w+)\s*;\s*$")
_IDENTIFIER = re.compile(r"[A-Za-z_]\w*")


def enabled() -> bool:
    """Whether builds share objects (``CX_BODYSIZE_OBJECT_CACHE`` is not ``0``)."""
    return os.environ.get("CX_BODYSIZE_OBJECT_CACHE", "1").strip() != "0"


def cache_folder() -> Path:
    """The object folder (:func:`cx_bodysize.engine.cache.objects_dir`)."""
    from cx_bodysize.engine.cache import objects_dir

    return objects_dir()


def toolchain(env: Mapping) -> str:
    """The toolchain part of an object's key: a build key's environment (``env``, its
    versions of Python, Brian2 and NumPy, the CPU's features, the compiler) but its
    sources."""
    return json.dumps({k: v for k, v in env.items() if k != "source"}, sort_keys=True)


def _sources(makefile: str) -> list[str]:
    m = re.search(r"^SRCS = (.*)$", makefile, flags=re.M)
    return m.group(1).split() if m else []


def _units(directory: Path, makefile: str) -> list[str]:
    """The C++ translation units of the build in ``directory``: the makefile's sources,
    and the in-process library's ``cx_lib.cpp`` if it has one."""
    units = [s for s in _sources(makefile) if s.endswith(".cpp")]
    return units + ["cx_lib.cpp"] if units and (directory / "cx_lib.cpp").is_file() else units


def _forced(flags: str) -> list[str]:
    """The headers the flags include in every unit (``-include NAME``)."""
    return re.findall(r"-include (\S+)", flags)


def _flags(makefile: str) -> str:
    return "\n".join(
        m.group(0) for m in re.finditer(r"^(OPTIMISATIONS|CXXFLAGS) = .*$", makefile, flags=re.M)
    )


def _headers(source: Path, root: Path, forced: list[str]) -> list[Path]:
    """The local headers ``source`` reads, as GCC finds them: the ``forced`` ones
    (``-include``) and each ``#include "NAME"`` beside the file that names it, else in
    ``root`` (``-I.``), and theirs in turn. A name found in neither is a system header."""
    seen: dict[Path, None] = {}
    todo = [(root, name) for name in forced] + [(source.parent, n) for n in _includes(source)]
    while todo:
        here, name = todo.pop()
        path = next((p for p in (here / name, root / name) if p.is_file()), None)
        if path is None or path.resolve() in seen:
            continue
        seen[path.resolve()] = None
        todo += [(path.parent, n) for n in _includes(path)]
    return sorted(seen)


def _includes(path: Path) -> list[str]:
    return _INCLUDE.findall(path.read_text(errors="replace"))


def cpu_features() -> str:
    """A digest of the CPU's feature flags (``-march=native`` compiles for them), from
    /proc/cpuinfo (``flags`` on x86, ``Features`` on ARM); empty where there is none."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            line = next((ln for ln in f if ln.startswith(("flags", "Features"))), "")
    except OSError:
        return ""
    flags = sorted(set(line.partition(":")[2].split()))
    return hashlib.sha256(" ".join(flags).encode()).hexdigest()[:16] if flags else ""


def _key(source: Path, root: Path, flags: str, toolchain: str) -> str:
    headers = _headers(source, root, _forced(flags))
    objects_h = (root / "objects.h").resolve()
    own = source.read_bytes()
    texts = {path: path.read_bytes() for path in headers}
    # Token pasting (##) could name a variable the text never spells: then objects.h whole.
    pasted = b"##" in own or any(b"##" in text for text in texts.values())
    names = set(_IDENTIFIER.findall(own.decode(errors="replace")))
    for path, text in texts.items():
        if path != objects_h:
            names |= set(_IDENTIFIER.findall(text.decode(errors="replace")))
    h = hashlib.sha256()
    for part in (toolchain, flags, source.relative_to(root).as_posix()):
        h.update(part.encode() + b"\0")
    h.update(own + b"\0")
    for path in headers:
        h.update(path.relative_to(root.resolve()).as_posix().encode() + b"\0")
        text = texts[path]
        if path == objects_h and not pasted:
            text = _declarations_named(text.decode(errors="replace"), names).encode()
        h.update(text + b"\0")
    return h.hexdigest()


def _declarations_named(objects_h: str, names: set[str]) -> str:
    """``objects.h`` as one translation unit reads it: without its comment lines, and
    without the one-line ``extern`` declarations of variables the unit never names.

    ``objects.h`` declares every array of the network, so it differs between networks of
    other shapes; a declaration of a variable that a unit never names, and a comment, put
    nothing in its object (no code, no symbol: an ``extern`` declaration needs no complete
    type). Every other line is kept as it is, the types of the variables the unit names
    among them. ``benchmarks/objcache_keys.py`` checks a build cache for a key that
    stands for two objects."""
    kept = []
    for line in objects_h.splitlines():
        if line.lstrip().startswith("//"):
            continue
        m = _EXTERN.match(line)
        if m is not None and m.group(1) not in names:
            continue
        kept.append(line)
    return "\n".join(kept)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def prefill(directory: Path, toolchain: str) -> dict[str, str] | None:
    """Put the cached objects of the build in ``directory`` in place and make make use
    them; returns the key of each object still to compile (its path in the build -> key).

    A build that cannot be read this way (no ``SRCS``), or a file that cannot be read or
    written on the way, leaves make to compile what it finds older than its sources
    (None): an object put in place is one compiled from the same text, whatever make
    then does with it."""
    directory = Path(directory)
    makefile = directory / "makefile"
    try:
        text = makefile.read_text()
        sources = _units(directory, text)
        if not sources:
            return None
        flags = _flags(text)
        folder = cache_folder()
        try:
            names = os.listdir(folder)
        except OSError:
            names = []
        held = {name.split("-")[0]: name for name in names if name.endswith(".o")}
        found, missing = [], {}
        for src in sources:
            obj = src[: -len(".cpp")] + ".o"
            key = _key(directory / src, directory, flags, toolchain)
            name = held.get(key)
            if name is not None and _take(folder / name, directory / obj):
                found.append(obj)
            else:
                missing[obj] = key
        # The precompiled header only if something is compiled, never a reason to compile.
        new = _PCH_LINE.sub("$(OBJS) make.deps: | \\1" if missing else "", text)
        if new != text:
            tmp = makefile.with_name("makefile.part")
            tmp.write_text(new)
            os.replace(tmp, makefile)
        for obj in found:
            os.utime(directory / obj)  # newer than the makefile, just rewritten
    except OSError:
        return None
    return missing


def _take(cached: Path, dest: Path) -> bool:
    """Copy ``cached`` to ``dest`` if its content is the one its name records; a damaged
    one is deleted (and compiled again)."""
    try:
        digest = cached.name.rsplit("-", 1)[1][: -len(".o")]
        data = cached.read_bytes()
    except (OSError, IndexError):
        return False
    if hashlib.sha256(data).hexdigest() != digest:
        with contextlib.suppress(OSError):
            cached.unlink()
        return False
    tmp = dest.with_name(dest.name + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, dest)
    with contextlib.suppress(OSError):
        os.utime(cached)  # recently used
    return True


def store(directory: Path, missing: dict[str, str] | None) -> int:
    """File the objects ``make`` compiled (those :func:`prefill` did not find); returns how
    many. Then the folder is trimmed to :data:`MAX_BYTES`."""
    folder = cache_folder()
    stored = 0
    if not missing:
        return stored
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for obj, key in missing.items():
            path = Path(directory) / obj
            if not path.is_file():
                continue
            digest = _sha(path)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".part")
            os.close(fd)
            try:
                shutil.copyfile(path, tmp)
                os.replace(tmp, folder / f"{key}-{digest}.o")
            finally:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            stored += 1
        _trim(folder)
    except OSError:
        pass  # a cache that cannot be written only costs the next build its compiles
    return stored


def _trim(folder: Path, limit: int = MAX_BYTES) -> None:
    entries = []
    for entry in os.scandir(folder):
        with contextlib.suppress(OSError):
            st = entry.stat()
            entries.append((st.st_mtime, st.st_size, entry.path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries):
        if total <= limit:
            break
        with contextlib.suppress(OSError):
            os.unlink(path)
            total -= size
