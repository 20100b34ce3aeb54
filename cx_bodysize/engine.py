"""The one place that decides how a Brian2 network runs.

Circuits (``pb``, ``output``, ...) describe equations and connectivity; they ask this
module for the code-generation class of their objects and never touch global Brian2
preferences, so that using cx_bodysize does not change how a user's own Brian2 scripts run.

Engines
-------
``"numpy"``
    Brian2's runtime with the numpy target: no compiler, the slowest per time step.
``"cython"``
    Brian2's runtime with the Cython target: compiled on first use (15-60 s), then cached
    in Brian2's own cache folder; much faster per time step.
``"auto"``
    Cython when a working compiler is found, else numpy. The check runs once per process.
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
    "codeobj_class",
    "default_engine",
    "run_network",
    "plain_brian2_runs",
]

#: The engine settings: ``"auto"`` (the fastest that works here), ``"numpy"``, ``"cython"``.
ENGINES = ("auto", "numpy", "cython")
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
    """Turn an engine setting into a concrete one (``"numpy"`` or ``"cython"``).

    Parameters
    ----------
    engine : {"auto", "numpy", "cython"} or None
        None means :func:`default_engine`.
    """
    name = default_engine() if engine is None else engine
    if name not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got engine={name!r}")
    if name == "auto":
        return "cython" if _cython_works() else "numpy"
    if name == "cython" and not _cython_works():
        raise ValueError("engine='cython' was asked for, but Brian2's Cython target is unavailable")
    return name


def codeobj_class(engine: str | None = None) -> type:
    """The Brian2 code-object class for an engine, to pass as ``codeobj_class=``."""
    name = resolve_engine(engine)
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
_shortcuts = True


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
