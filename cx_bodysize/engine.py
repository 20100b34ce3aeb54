"""The one place that decides how a Brian2 network runs.

Circuits (``pb``, ``output``, ...) describe equations and connectivity; they ask this
module for the code-generation class of their objects and never touch global Brian2
preferences, so that using cx_bodysize does not change how a user's own Brian2 scripts run.

Engines
-------
``"standalone"``
    Brian2's ``cpp_standalone`` device: the network is generated and compiled once per
    shape (about 15 s), kept in a cache folder shared by all processes
    (:mod:`cx_bodysize.standalone`), and every run is one call of the compiled binary with
    the run's inputs (``run_args``). Networks with a compiled form use it: the PB network,
    with or without its decision neuron. Others (EB, FB) fall back to the runtime.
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

Every engine gives the same decisions: ``tests/test_engines.py`` compares them on the
accuracy grid, and ``docs/performance.md`` has the figures.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import logging
import os

import brian2 as b2
import brian2.core.network as _brian_network

__all__ = [
    "ENGINES",
    "resolve_engine",
    "runtime_engine",
    "codeobj_class",
    "default_engine",
    "run_network",
    "plain_brian2_runs",
]

#: The engine settings: ``"auto"`` (the fastest that works here), ``"standalone"``,
#: ``"runtime"``, and the runtime's two targets ``"numpy"`` and ``"cython"``.
ENGINES = ("auto", "standalone", "runtime", "numpy", "cython")
_log = logging.getLogger(__name__)


def default_engine() -> str:
    """The engine used when none is given: ``$CX_BODYSIZE_ENGINE`` or ``"auto"``."""
    name = os.environ.get("CX_BODYSIZE_ENGINE", "auto")
    if name not in ENGINES:
        raise ValueError(f"CX_BODYSIZE_ENGINE must be one of {ENGINES}, got {name!r}")
    return name


@functools.lru_cache(maxsize=1)
def _cython_works() -> bool:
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
    if name not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got engine={name!r}")
    if name == "auto":
        from cx_bodysize import standalone

        if standalone.available():
            return "standalone"
        name = "runtime"
    if name == "standalone":
        from cx_bodysize import standalone

        if not standalone.available():
            raise ValueError(
                "engine='standalone' was asked for, but no C++ compiler and make were found "
                f"({standalone.missing_tools()} missing)"
            )
        return name
    if name == "runtime":
        return "cython" if _cython_works() else "numpy"
    if name == "cython" and not _cython_works():
        raise ValueError("engine='cython' was asked for, but Brian2's Cython target is unavailable")
    return name


def runtime_engine(engine: str | None = None) -> str:
    """The runtime target (``"cython"`` or ``"numpy"``) for networks without a compiled form.

    ``"standalone"`` (also reached through ``"auto"``) maps to the runtime's best target.
    """
    name = resolve_engine(engine)
    if name == "standalone":
        return "cython" if _cython_works() else "numpy"
    return name


def codeobj_class(engine: str | None = None) -> type:
    """The Brian2 runtime code-object class for an engine, to pass as ``codeobj_class=``.

    ``"standalone"`` gives the runtime class of :func:`runtime_engine`.
    """
    name = runtime_engine(engine)
    if name == "cython":
        from brian2.codegen.runtime.cython_rt import CythonCodeObject

        return CythonCodeObject
    return b2.NumpyCodeObject


class _YoungGenerationGC:
    """Stands in for the ``gc`` module inside ``brian2.core.network`` during a run.

    ``Network.run`` calls ``gc.collect()`` on every call, to warn about Brian objects that
    were created but not added to a network. A full collection walks the whole heap: with
    a few networks built it cost about 60 of the 100 ms of one PB decision here. A
    collection of the youngest generation still finds such fresh objects and costs well
    under a millisecond.
    """

    def collect(self, generation: int = 2) -> int:
        return gc.collect(0)

    def __getattr__(self, name: str):
        return getattr(gc, name)


_YOUNG_GC = _YoungGenerationGC()
#: ``CX_BODYSIZE_PLAIN_RUNS=1`` makes every run a plain Brian2 run (for baselines).
_shortcuts = os.environ.get("CX_BODYSIZE_PLAIN_RUNS", "") != "1"


@contextlib.contextmanager
def plain_brian2_runs():
    """Within this block, networks run exactly as a plain Brian2 script runs them.

    Used by ``benchmarks/bench.py`` to measure Brian2's plain runtime loop as the baseline.
    """
    global _shortcuts
    before, _shortcuts = _shortcuts, False
    try:
        yield
    finally:
        _shortcuts = before


def run_network(net: b2.Network, duration: b2.Quantity) -> None:
    """Run a Brian2 network for ``duration``, without a full garbage collection per run."""
    if not _shortcuts:
        net.run(duration)
        return
    original = _brian_network.gc
    _brian_network.gc = _YOUNG_GC
    try:
        net.run(duration)
    finally:
        _brian_network.gc = original
