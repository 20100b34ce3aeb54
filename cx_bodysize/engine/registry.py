"""The engines, one object each, in one registry: the built-in ones and those a user adds.

As Brian2 keeps its devices in ``brian2.devices.device.all_devices`` (``runtime``,
``cpp_standalone``, and any a package registers), cx_bodysize keeps its engines in
:data:`~cx_bodysize.engine.select.ALL_ENGINES`, name -> :class:`Engine`. The built-in
ones are added here with :func:`add_engine`, the function through which
:func:`~cx_bodysize.engine.register_engine` adds a user's. An engine says how to run a
builder's network and what it can do; nothing outside this module asks for an engine by
its name:

* ``"standalone"`` (:class:`StandaloneEngine`): compiled builds in a cache
  (:mod:`cx_bodysize.engine.compiled`), planned in chunks of the built sizes, run side by
  side on the cores, built in the background;
* ``"cython"`` and ``"numpy"`` (:class:`RuntimeEngine`): Brian2's runtime with that target,
  in equal chunks of at most ``max_chunk``;
* a registered one (:class:`CustomEngine`): its ``make_runner(builder, spec)``; the runtime
  for the circuits that step Brian2 themselves (EB, FB).

``"auto"`` and ``"runtime"`` are settings, not engines: :func:`~cx_bodysize.engine.select.resolve_engine`
turns them into one of these names.
"""

from __future__ import annotations

from collections.abc import Mapping

from cx_bodysize.engine.batching import equal_chunks, plan_chunks
from cx_bodysize.engine.select import ALL_ENGINES, ENGINES, codeobj_class, resolve_engine

__all__ = [
    "Engine",
    "RuntimeEngine",
    "StandaloneEngine",
    "CustomEngine",
    "add_engine",
    "get_engine",
]


class Engine:
    """How networks run: the interface every engine has (the defaults are the runtime's).

    Attributes
    ----------
    name : str
        The engine's name (``engine=name`` everywhere an engine is asked for).
    keeps_objects : bool
        Whether a network's Brian2 objects live in this process (``brian_objects()``).
    side_by_side : bool
        Whether a batch's chunks run at the same time (one per core).
    builds : bool
        Whether networks are built ahead of their runs (``prefetch``, ``built_runner``).
    """

    name: str = ""
    keeps_objects = True
    side_by_side = False
    builds = False

    def runner(self, builder: str, spec: Mapping):
        """The runner of ``builder``'s network for ``spec``: ``run(inputs, stop_early=...)``
        returns each monitor's (indices, times in ms)."""
        raise NotImplementedError

    def runs(self, spec: Mapping) -> bool:
        """Whether this engine runs a network of ``spec`` itself (else the runtime does)."""
        return True

    def built_runner(self, builder: str, spec: Mapping):
        """The runner if it needs no build now, else None (an engine that builds nothing
        ahead: the runner itself)."""
        return self.runner(builder, spec)

    def prefetch(self, builder: str, spec: Mapping) -> bool:
        """Start building ``spec``'s network in the background; whether one was started."""
        return False

    def building(self, builder: str, spec: Mapping) -> bool:
        """Whether this process is building ``spec``'s network in the background."""
        return False

    def plan(self, total: int, max_chunk: int) -> list[int]:
        """Chunk sizes for a batch of ``total`` cases, each one run of a network."""
        return equal_chunks(total, max_chunk)

    def runtime(self) -> str:
        """The runtime target (``"cython"`` or ``"numpy"``) of the circuits that step Brian2
        from Python (EB, FB) under this engine."""
        return resolve_engine("runtime")

    def runtime_runner(self, builder, spec: Mapping, *, quick_compile: bool = False):
        """A runtime runner of ``builder``'s network on :meth:`runtime`'s target (for the
        circuits that step it themselves, in short runs)."""
        from cx_bodysize.engine.runtime import RuntimeRunner

        return RuntimeRunner(
            builder, spec, codeobj_class(self.runtime()), quick_compile=quick_compile
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class RuntimeEngine(Engine):
    """Brian2's runtime with one code-generation target (``"cython"`` or ``"numpy"``)."""

    def __init__(self, target: str) -> None:
        self.name = target

    def runner(self, builder: str, spec: Mapping):
        return self.runtime_runner(builder, spec)

    def runtime(self) -> str:
        return self.name


class StandaloneEngine(Engine):
    """Brian2's ``cpp_standalone`` device: builds cached per machine, one binary call a run
    (:mod:`cx_bodysize.engine.compiled`), for networks whose spec is plain data; the
    others on the runtime."""

    name = "standalone"
    keeps_objects = False
    side_by_side = True
    builds = True

    def runs(self, spec: Mapping) -> bool:
        from cx_bodysize.engine.compiled import is_plain

        return is_plain(spec)

    def runner(self, builder: str, spec: Mapping):
        if self.runs(spec):
            from cx_bodysize.engine.compiled import CompiledRunner

            return CompiledRunner.get(builder, dict(spec))
        return self.runtime_runner(builder, spec)

    def built_runner(self, builder: str, spec: Mapping):
        if self.runs(spec):
            from cx_bodysize.engine.compiled import CompiledRunner

            return CompiledRunner.cached(builder, dict(spec))
        return self.runner(builder, spec)

    def prefetch(self, builder: str, spec: Mapping) -> bool:
        from cx_bodysize.engine.compiled import CompiledRunner

        return bool(CompiledRunner.prefetch(builder, dict(spec)))

    def building(self, builder: str, spec: Mapping) -> bool:
        from cx_bodysize.engine.compiled import CompiledRunner

        return self.runs(spec) and CompiledRunner.building(builder, dict(spec))

    def plan(self, total: int, max_chunk: int) -> list[int]:
        return plan_chunks(total)


class CustomEngine(Engine):
    """An engine added with :func:`~cx_bodysize.engine.register_engine`: its
    ``make_runner(builder, spec)`` runs the networks built through
    :func:`~cx_bodysize.engine.runner`; EB and FB use the runtime's best target."""

    def __init__(self, name: str, make_runner) -> None:
        self.name = name
        self.make_runner = make_runner

    def runner(self, builder: str, spec: Mapping):
        return self.make_runner(builder, spec)


def add_engine(engine: Engine, *, _built_in: bool = False) -> Engine:
    """Add ``engine`` to the registry under ``engine.name``; returns it.

    Raises
    ------
    ValueError
        For a name that is taken or a built-in setting (:data:`~cx_bodysize.engine.select.ENGINES`),
        or not an identifier.
    """
    name = engine.name
    taken = name in ALL_ENGINES or (name in ENGINES and not _built_in)
    if not isinstance(name, str) or not name.isidentifier() or taken:
        raise ValueError(
            f"an engine needs a new identifier for a name (not one of "
            f"{tuple(dict.fromkeys(ENGINES + tuple(ALL_ENGINES)))}), got {name!r}"
        )
    ALL_ENGINES[name] = engine
    return engine


def get_engine(engine: str | None = None) -> Engine:
    """The :class:`Engine` of an engine setting (``"auto"``, ``"runtime"``, a name, or None
    for the default), resolved as :func:`~cx_bodysize.engine.select.resolve_engine` does."""
    return ALL_ENGINES[resolve_engine(engine)]


for _engine in (StandaloneEngine(), RuntimeEngine("cython"), RuntimeEngine("numpy")):
    if _engine.name not in ALL_ENGINES:  # a reload keeps the first
        add_engine(_engine, _built_in=True)
del _engine
