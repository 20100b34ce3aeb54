"""Which engine runs a network: the names, what this machine can do, and the choice.

Engines
-------
``"standalone"``
    Brian2's ``cpp_standalone`` device: a network is generated and compiled once per shape
    (``first_build_s`` of ``benchmarks/bench.py``), kept in a cache folder shared by all
    processes (:mod:`cx_bodysize.engine.compiled`), and every run is one run of the
    compiled binary with the run's inputs (kept loaded for small batches). Networks whose builder spec is plain data use it; the others
    (EB, FB, readouts without a spec) run on the runtime.
``"runtime"``
    Brian2's runtime: the Cython target when it works here, else numpy.
``"numpy"``
    Brian2's runtime with the numpy target: no compiler, the slowest per time step.
``"cython"``
    Brian2's runtime with the Cython target: compiled on first use (15-60 s), then cached
    in Brian2's own cache folder; much faster per time step than numpy.
``"auto"``
    The fastest that works here: standalone when a C++ compiler and ``make`` are found,
    else the runtime. The checks run once per process.
"""

from __future__ import annotations

import functools
import logging
import os
import shutil
import sys

import brian2 as b2

__all__ = [
    "ENGINES",
    "ALL_ENGINES",
    "engine_names",
    "default_engine",
    "resolve_engine",
    "runtime_engine",
    "codeobj_class",
    "missing_tools",
    "compiler_available",
]


def _install_excepthook() -> None:
    """Leave Brian2's "unexpected error" banner (and its kept debug files) to Brian2's own errors.

    Importing Brian2 replaces ``sys.excepthook`` with one that reports *any* uncaught
    exception as a possible Brian2 bug and keeps a ``brian_debug_*`` log in the temporary
    folder. A bad argument refused by this package (a ValueError, TypeError or OSError
    raised outside Brian2's modules) is not one: it goes to Python's plain hook.
    """
    brian_hook = sys.excepthook
    if getattr(brian_hook, "_cx_bodysize", False):
        return

    def hook(exc_type, exc, tb):
        last = tb
        while last is not None and last.tb_next is not None:
            last = last.tb_next
        module = last.tb_frame.f_globals.get("__name__", "") if last is not None else ""
        if issubclass(exc_type, ValueError | TypeError | OSError) and not module.startswith(
            "brian2"
        ):
            return sys.__excepthook__(exc_type, exc, tb)
        return brian_hook(exc_type, exc, tb)

    hook._cx_bodysize = True
    sys.excepthook = hook


_install_excepthook()

#: The built-in engine settings: ``"auto"`` (the fastest that works here),
#: ``"standalone"``, ``"runtime"``, and the runtime's two targets ``"numpy"`` and ``"cython"``.
ENGINES = ("auto", "standalone", "runtime", "numpy", "cython")
_log = logging.getLogger(__name__)
#: Every engine, name -> :class:`~cx_bodysize.engine.registry.Engine`, as Brian2's
#: ``all_devices``: the built-in ``"standalone"``, ``"cython"`` and ``"numpy"``, added by
#: :mod:`cx_bodysize.engine.registry`, and those added with
#: :func:`cx_bodysize.engine.register_engine`.
ALL_ENGINES: dict = {}


def _registered() -> list[str]:
    """The names of the engines added with :func:`cx_bodysize.engine.register_engine`."""
    return sorted(name for name in ALL_ENGINES if name not in ENGINES)


def engine_names() -> tuple[str, ...]:
    """Every engine setting: the built-in ones and the registered ones."""
    return ENGINES + tuple(_registered())


def default_engine() -> str:
    """The engine used when none is given: ``$CX_BODYSIZE_ENGINE`` or ``"auto"``.

    Raises
    ------
    ValueError
        If ``$CX_BODYSIZE_ENGINE`` names no engine.
    """
    name = os.environ.get("CX_BODYSIZE_ENGINE", "auto")
    if name not in engine_names():
        raise ValueError(f"CX_BODYSIZE_ENGINE must be one of {engine_names()}, got {name!r}")
    return name


def missing_tools() -> list[str]:
    """The tools a compiled build needs that are not on PATH (empty: none missing)."""
    missing = []
    if shutil.which(os.environ.get("CXX", "g++")) is None and shutil.which("c++") is None:
        missing.append("a C++ compiler (g++ or c++)")
    if shutil.which("make") is None:
        missing.append("make")
    return missing


@functools.lru_cache(maxsize=1)
def compiler_available() -> bool:
    """Whether compiled builds can be made here (a C++ compiler and make on PATH)."""
    return not missing_tools()


def _c_compiler_available() -> bool:
    cc = os.environ.get("CC", "gcc")
    return shutil.which(cc) is not None or shutil.which("cc") is not None


@functools.lru_cache(maxsize=1)
def _cython_works() -> bool:
    # Brian2's check finds its own cached test module even when no compiler is left on
    # the machine, and the first real compile then fails: look for the compiler first.
    if not _c_compiler_available():
        _log.info("no C compiler on PATH: Brian2's Cython target is not used (numpy instead)")
        return False
    try:
        from brian2.codegen.runtime.cython_rt import CythonCodeObject

        return bool(CythonCodeObject.is_available())
    except Exception as exc:  # pragma: no cover - depends on the machine
        _log.info("Cython target unavailable (%s); using numpy", exc)
        return False


def resolve_engine(engine: str | None = None) -> str:
    """Turn an engine setting into a concrete one: ``"standalone"``, ``"cython"`` or ``"numpy"``.

    Parameters
    ----------
    engine : {"auto", "standalone", "runtime", "numpy", "cython"} or None
        None means :func:`default_engine`.

    Raises
    ------
    ValueError
        For an unknown name, or an engine that cannot run here (naming what is missing).
    """
    name = default_engine() if engine is None else engine
    if name in ALL_ENGINES and name not in ENGINES:
        return name
    if name not in ENGINES:
        raise ValueError(f"engine must be one of {engine_names()}, got engine={name!r}")
    if name == "auto":
        if compiler_available():
            return "standalone"
        name = "runtime"
    if name == "standalone":
        if not compiler_available():
            raise ValueError(
                "engine='standalone' was asked for, but no C++ compiler and make were found "
                f"({', '.join(missing_tools())} missing); use engine='runtime'"
            )
        return name
    if name == "runtime":
        return "cython" if _cython_works() else "numpy"
    if name == "cython" and not _cython_works():
        raise ValueError(
            "engine='cython' was asked for, but Brian2's Cython target is unavailable "
            "(no C compiler, or Cython failed); use engine='numpy'"
        )
    return name


def runtime_engine(engine: str | None = None) -> str:
    """The runtime target (``"cython"`` or ``"numpy"``) for networks without a compiled form.

    ``"standalone"`` (also reached through ``"auto"``) and registered engines map to the
    runtime's best target.
    """
    name = resolve_engine(engine)
    if name not in ("cython", "numpy"):
        return "cython" if _cython_works() else "numpy"
    return name


def codeobj_class(engine: str | None = None) -> type:
    """The Brian2 runtime code-object class for an engine, to pass as ``codeobj_class=``.

    ``"standalone"`` gives the runtime class of :func:`runtime_engine`.
    """
    name = runtime_engine(engine)
    if name == "cython":
        from cx_bodysize.engine.runtime import cython_code_object_class

        return cython_code_object_class()  # Brian2's, keyed by its flags, shared across names
    return b2.NumpyCodeObject
