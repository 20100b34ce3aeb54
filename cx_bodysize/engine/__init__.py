"""The engine layer: how Brian2 runs a network. It knows no circuit.

Circuits (``pb``, ``output``, ``eb``, ``fb``) describe equations and connectivity in a
*builder*, a public function that makes the Brian2 objects of one network from a plain
spec and names its inputs and monitors (:class:`~cx_bodysize.engine.network.Built`). The
engine runs it:

* :mod:`~cx_bodysize.engine.select`: the engine names and what this machine can do;
* :mod:`~cx_bodysize.engine.registry`: the engines, one object each, built-in and added
  alike (as Brian2's ``all_devices``), :func:`get_engine` for a setting;
* :mod:`~cx_bodysize.engine.scheduler`: a batch of cases run in chunks, as the engine plans;
* :mod:`~cx_bodysize.engine.runtime`: the runtime runner (built once, store/restore, early
  stop), for every engine and every network;
* :mod:`~cx_bodysize.engine.compiled`: the compiled runner (``cpp_standalone`` builds,
  cached per machine, one binary call per run), for plain-data specs;
* :mod:`~cx_bodysize.engine.build`: the compiled builds (their keys, made once in a child
  process, checked, prefetched in the background);
* :mod:`~cx_bodysize.engine.batching`: chunk plans and side-by-side chunks.

:func:`runner` asks the engine of a setting for the runner of a builder and a spec. Adding a
compiled network is a new builder, not an edit here (``docs/contributing.md``). Circuits
never touch Brian2's global preferences or device, so that using cx_bodysize does not
change how a user's own Brian2 scripts run.
"""

from __future__ import annotations

from collections.abc import Mapping

from cx_bodysize.engine.network import (
    Built,
    load_builder,
    plain_brian2_runs,
    run_network,
    source_digest,
)
from cx_bodysize.engine.registry import CustomEngine, Engine, add_engine, get_engine
from cx_bodysize.engine.select import (
    ALL_ENGINES,
    ENGINES,
    codeobj_class,
    compiler_available,
    default_engine,
    engine_names,
    missing_tools,
    resolve_engine,
    runtime_engine,
)

__all__ = [
    "ALL_ENGINES",
    "ENGINES",
    "Engine",
    "add_engine",
    "get_engine",
    "Built",
    "codeobj_class",
    "compiler_available",
    "default_engine",
    "engine_names",
    "load_builder",
    "missing_tools",
    "plain_brian2_runs",
    "register_engine",
    "resolve_engine",
    "run_network",
    "runner",
    "prefetch",
    "built_runner",
    "building",
    "runtime_engine",
    "source_digest",
]


def runner(builder: str, spec: Mapping, engine: str | None = None):
    """The runner of ``builder``'s network for ``spec`` on ``engine``.

    Parameters
    ----------
    builder : str
        ``"package.module:function"`` (see :mod:`cx_bodysize.engine.network`).
    spec : mapping
        The builder's spec, with ``"batch"``.
    engine : str, optional
        An engine setting (:data:`ENGINES`, or a registered name); a concrete one is best
        (:func:`resolve_engine`).

    Returns
    -------
    CompiledRunner or RuntimeRunner
        The engine's (:meth:`Engine.runner <cx_bodysize.engine.registry.Engine.runner>`):
        on ``"standalone"`` compiled when the spec is plain data, else the runtime runner
        of the engine's runtime target. Both have ``run(inputs, stop_early=...)``
        returning each monitor's (indices, times in ms).
    """
    return get_engine(engine).runner(builder, spec)


def prefetch(builder: str, specs, engine: str | None = None) -> int:
    """Start building ``builder``'s networks for ``specs`` in the background, on an engine
    that builds ahead (elsewhere nothing to build); returns how many were started."""
    e = get_engine(engine)
    return sum(bool(e.prefetch(builder, dict(spec))) for spec in specs)


def built_runner(builder: str, spec: Mapping, engine: str | None = None):
    """The runner of :func:`runner` if it needs no build now, else None.

    On the compiled engine: the build if it is loaded or complete in the cache (None while
    it is not built yet); on every other engine the runner itself (nothing to compile).
    """
    return get_engine(engine).built_runner(builder, spec)


def building(builder: str, spec: Mapping, engine: str | None = None) -> bool:
    """Whether this process is building ``builder``'s network for ``spec`` in the background
    (started by :func:`prefetch`; False once it is built, or if the build failed)."""
    return bool(get_engine(engine).building(builder, spec))


def register_engine(name: str, make_runner) -> None:
    """Add an engine: ``make_runner(builder, spec)`` returns a runner with ``run(inputs,
    stop_early=...)`` (as :class:`~cx_bodysize.engine.runtime.RuntimeRunner`).

    It joins the registry of the built-in engines (:data:`ALL_ENGINES`) as a
    :class:`~cx_bodysize.engine.registry.CustomEngine`. Networks built through
    :func:`runner` (the PB network and its readouts) then accept ``engine=name``; circuits
    that step the runtime themselves (EB, FB) use the runtime's best target under it.
    ``docs/contributing.md`` shows one. An engine with more to say (its own chunk plan,
    builds ahead) subclasses :class:`~cx_bodysize.engine.registry.Engine` and is added with
    :func:`~cx_bodysize.engine.registry.add_engine`.

    Raises
    ------
    ValueError
        For a name that is a built-in engine or taken, or not an identifier.
    """
    if not callable(make_runner):
        raise ValueError(f"make_runner must be callable, got {make_runner!r}")
    add_engine(CustomEngine(name, make_runner))
