"""What a circuit hands the engine: a builder, and the network it builds.

A *builder* is a public function of a circuit module, named by its dotted path
(``"cx_bodysize.pb:build_network"``), that makes the Brian2 objects of one network from a
plain *spec* (a dict of numbers, strings, lists and dicts, with its ``"batch"`` size)::

    def build_network(spec: dict, codeobj_class: type | None) -> Built

``codeobj_class`` is the runtime's code-object class, or None (or the engine's own class)
under a compiled build. The builder names the network's per-run inputs and its spike
monitors in the :class:`Built` it returns; the engine does the rest (store/restore, early
stop, compiled builds, batching). The engine never imports a circuit: it imports the
builder by name, and a compiled build digests the builder's own source (:func:`source_digest`),
so a change to the circuit rebuilds it.
"""

from __future__ import annotations

import ast
import contextlib
import gc
import hashlib
import importlib
import importlib.util
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import brian2 as b2
import brian2.core.network as _brian_network

__all__ = ["Built", "load_builder", "source_digest", "run_network", "plain_brian2_runs"]


@dataclass
class Built:
    """The Brian2 objects of one network, as a builder returns them.

    Attributes
    ----------
    network : brian2.Network
        Every object of the network (groups, synapses, monitors), with named objects and
        one named clock, so that Brian2's generated code can be reused.
    duration : brian2.Quantity, s
        Length of one run (a decision window), with its unit.
    inputs : dict of str -> (group, str)
        The per-run inputs: a name, and the group (or synapses) and variable it sets.
        Values are given to a run in SI base units, one per element of the variable (or a
        scalar for a shared variable, or broadcast).
    monitors : dict of str -> brian2.SpikeMonitor
        The spike monitors whose (indices, times) a run returns, by name.
    stop_on : str, optional
        A monitor whose first spike may end a single run early (``stop_early=True``).
    objects : dict
        Anything else the circuit wants back (its groups, to read state after a run).
    """

    network: b2.Network
    duration: Any
    inputs: dict[str, tuple[Any, str]]
    monitors: dict[str, Any]
    stop_on: str | None = None
    objects: dict[str, Any] = field(default_factory=dict)


def load_builder(name: str) -> Callable[[Mapping, type | None], Built]:
    """The builder function named ``"package.module:function"``.

    Raises
    ------
    ValueError
        If the name is malformed or names no function.
    """
    if not isinstance(name, str) or name.count(":") != 1:
        raise ValueError(f"a builder is named 'package.module:function', got {name!r}")
    module, attr = name.split(":")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"no builder {name!r}: {exc}") from None
    if not callable(fn):
        raise ValueError(f"builder {name!r} is not a function")
    return fn


def _module_file(name: str) -> Path | None:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):  # "package.module.attribute": not a module
        return None
    if spec is None or spec.origin in (None, "built-in", "frozen"):
        return None
    return Path(spec.origin)


def _imports(path: Path, module: str, is_package: bool, top: str) -> set[str]:
    """Modules of package ``top`` that ``path`` imports anywhere (functions included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    base = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == top}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join(parts + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != top:
                continue
            out.add(target)
            out |= {f"{target}.{a.name}" for a in node.names}
    return out


def source_digest(modules: list[str], extra_files: list[Path] = ()) -> str:
    """SHA-256 of the source of ``modules`` and of every module of their packages they
    import, transitively (function-level imports included), plus ``extra_files``."""
    seen: dict[str, Path] = {}
    todo = list(modules)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_file(name)
        if path is None or path.suffix != ".py":
            # "pkg.mod.name" imported from a module: the module itself is what counts.
            if "." in name:
                todo.append(name.rsplit(".", 1)[0])
            continue
        seen[name] = path
        todo += sorted(_imports(path, name, path.name == "__init__.py", name.split(".")[0]))
    h = hashlib.sha256()
    for name in sorted(seen):
        h.update(name.encode())
        h.update(seen[name].read_bytes())
    for f in extra_files:
        h.update(Path(f).read_bytes())
    return h.hexdigest()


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


class _CodeReuse:
    """Brian2's code objects of a network, kept from one run to the next.

    ``Network.run`` makes every code object again at every run (Brian2 allows parameters
    to change between runs), most of it hashing the variables for Brian2's code cache. A
    circuit stepped in many short pieces from Python (the EB and FB of the arena) spent
    most of its time there (``benchmarks/bench.py``: ``arena_experiment_s`` against
    ``arena_experiment_new_code_s``). A
    network that ran before keeps them when nothing a code object captures can have
    changed since: the same objects, each as active as before, the same sizes (neurons,
    synapses) and the same namespace entries (the same objects, of the same value). Then each object's
    ``create_code_objects`` is skipped for the run; anything else (unit checks, spike
    queues, the run itself) is Brian2's as always. Otherwise the run is a plain run, after
    which the new state is remembered. ``CX_BODYSIZE_CODE_REUSE=0`` makes every run make
    them again.
    """

    def __init__(self) -> None:
        import weakref

        self._state: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self.kept = 0  # runs that kept their code objects (for tests and benchmarks)

    @staticmethod
    def _signature(net: b2.Network) -> tuple:
        parts = []
        for obj in net.sorted_objects:
            namespace = getattr(obj, "namespace", None)
            items = tuple((k, id(v), _plain(v)) for k, v in sorted((namespace or {}).items()))
            parts.append((id(obj), obj.active, _size(obj), items))
        return tuple(parts)

    def run(self, net: b2.Network, duration: Any) -> None:
        signature = self._signature(net)
        if self._state.get(net) != signature:
            net.run(duration, namespace={})
            self._state[net] = signature  # a run changes none of what it holds
            return
        self.kept += 1
        runners = [o for o in net.sorted_objects if hasattr(o, "create_code_objects")]
        stepped = []
        for obj in runners:
            obj.create_code_objects = _keep
            if _DIRECT_STEPS:
                step = _direct_step(obj)
                if step is not None:
                    obj.run = step
                    stepped.append(obj)
        try:
            net.run(duration, namespace={})
        finally:
            for obj in runners:
                del obj.create_code_objects
            for obj in stepped:
                del obj.run


#: ``CX_BODYSIZE_DIRECT_STEPS=0`` steps kept runs through Brian2's own calls (for benchmarks).
_DIRECT_STEPS = os.environ.get("CX_BODYSIZE_DIRECT_STEPS", "1").strip() != "0"


def _calls_as_brian2(co) -> bool:
    """Whether calling code object ``co`` is Brian2's Cython call: the namespace's
    non-constant values updated, then the compiled ``run`` block on the namespace."""
    from brian2.codegen.codeobject import CodeObject
    from brian2.codegen.runtime.cython_rt import CythonCodeObject

    cls = co.__class__  # Brian2 holds its code objects through weakref proxies
    return (
        isinstance(co, CythonCodeObject)
        and (cls.__call__ is CodeObject.__call__ or getattr(cls, "calls_as_brian2", False))
        and cls.run is CodeObject.run
        and cls.run_block is CythonCodeObject.run_block
        and cls.update_namespace is CythonCodeObject.update_namespace
    )


def _direct_step(obj) -> Callable[[], None] | None:
    """A time step of ``obj`` in a kept run: what Brian2's ``obj.run()`` does (each code
    object's namespace updated, then its compiled ``run`` block), with the compiled blocks
    called directly, not through four Python calls each. None where a class of ``obj`` or
    of its code objects is not Brian2's (or the engine's, which calls as Brian2's)."""
    from brian2.core.base import BrianObject, BrianObjectException

    if type(obj).run is not BrianObject.run:
        return None
    if not all(_calls_as_brian2(co) for co in obj._code_objects):
        return None
    calls = tuple(
        (co.compiled_code["run"].main, co.namespace, tuple(co.nonconstant_values), co)
        for co in obj._code_objects
        if co.compiled_code.get("run")
    )

    def step() -> None:
        for main, namespace, nonconstant, co in calls:
            for name, value in nonconstant:
                namespace[name] = value()
            try:
                main(namespace)
            except Exception as exc:  # as Brian2's run_block reports it
                raise BrianObjectException(
                    "An exception occured during the execution of the 'run' block of code "
                    f"object '{co.name}'.\n",
                    co.owner,
                ) from exc

    return step


def _keep(run_namespace) -> None:
    """A ``create_code_objects`` that keeps the code objects of the last run."""


def _size(obj) -> int | None:
    """Neurons of a group, synapses of a synapse object (a monitor's length is its record)."""
    if isinstance(obj, b2.Synapses | b2.NeuronGroup):
        return len(obj)
    return None


def _plain(value) -> Any:
    """A comparable stand-in of a namespace value: the value itself where it is hashable;
    else its type (its identity is compared too: code objects hold a reference to it, so
    an array changed in place is seen by the kept ones, and a new one is not)."""
    try:
        hash(value)
    except TypeError:
        return type(value).__name__
    return value


_CODE_REUSE = _CodeReuse()


def run_network(net: b2.Network, duration: Any) -> None:
    """Run a Brian2 network for ``duration``: without a full garbage collection per run,
    and with the code objects of its last run where nothing they capture changed
    (``_CodeReuse``); as plain Brian2 within :func:`plain_brian2_runs`.

    The run's namespace is empty: every name an equation uses comes from its group's own
    namespace (or Brian2's units and functions), never from a caller's local variables.
    """
    if not _shortcuts:
        net.run(duration, namespace={})
        return
    original = _brian_network.gc
    _brian_network.gc = _YOUNG_GC
    try:
        if os.environ.get("CX_BODYSIZE_CODE_REUSE", "1").strip() == "0":
            net.run(duration, namespace={})
        else:
            _CODE_REUSE.run(net, duration)
    finally:
        _brian_network.gc = original
