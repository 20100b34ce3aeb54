"""The runtime runner: a network built once in this process, reset with store()/restore().

:class:`RuntimeRunner` builds a circuit's network from its builder (Brian2's runtime
device, the code-object class of the chosen target), stores its initial state, and runs
it with per-run inputs. Repeated runs restore the stored state; a circuit that keeps its
state from one phase to the next (the EB's bump) runs with ``reset=False``. Once its
objects are handed to a user (:meth:`RuntimeRunner.track_edits`), what the user changes
on them between runs joins the stored state, so that the next run uses it.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import threading
from collections.abc import Collection, Mapping
from typing import Any

import brian2 as b2
import numpy as np

from cx_bodysize.engine.network import Built, load_builder, run_network

__all__ = [
    "RuntimeRunner",
    "UnkeptEditError",
    "spikes_of",
    "check_runtime_device",
    "cython_code_object_class",
    "no_debug_info",
]


class UnkeptEditError(RuntimeError):
    """A change to a runtime network's Brian2 objects that its reset cannot keep."""


#: A device array's name in generated code: ``_array_<owner>_<variable>`` or
#: ``_dynamic_array_<owner>_<variable>``; the code's own names for it add a prefix
#: (``_buf_``, ``_num``).
_ARRAY_NAME = re.compile(r"(?:_dynamic)?_array_\w+")
_BLOCKS = ("before_run", "run", "after_run")
#: A module-level variable that a code object's calls change (``global _curbuf`` of
#: Brian2's ``synapses_create_generator``); the function namespaces' own globals
#: (``_namespace...``) are set again at every call.
_GLOBALS = re.compile(r"^[ \t]*global[ \t]+([\w \t,]+)$", re.MULTILINE)


def _keeps_module_state(code: str) -> bool:
    """True if ``code`` declares a module-level variable ``global`` that is not a
    function namespace's."""
    names = (n.strip() for line in _GLOBALS.findall(code) for n in line.split(","))
    return any(not name.startswith("_namespace") for name in names)


def owner_free_names(code: str, keys: Collection[str]) -> dict[str, str]:
    """The renaming that takes the owner's name out of a code object's code.

    Brian2 names a group's arrays after the group (``_array_eb_epg_v``), so two groups with
    the same equations generate code that differs only in those names, and each is compiled
    as its own Cython module. The renaming maps each array name of ``code`` that is a key of
    the code object's namespace (``keys``) to ``_cxarray<i>_``, numbered in the order of
    first appearance, so such code objects generate the same code and share one module.
    Empty if a new name already occurs in ``code``, or if the code keeps state in its
    module between calls: Brian2's ``synapses_create_generator`` buffers its synapses in
    a module-level ``_curbuf`` and resets it only when a call ends without an error, so a
    shared module could hand one group's pending synapses to another. Such code is
    compiled as it was, one module per group, as Brian2 does.
    """
    if _keeps_module_state(code):
        return {}
    mapping: dict[str, str] = {}
    for name in _ARRAY_NAME.findall(code):
        if name in keys and name not in mapping:
            mapping[name] = f"_cxarray{len(mapping)}_"
    if any(new in code for new in mapping.values()):
        return {}
    return mapping


def rename(code: str, mapping: Mapping[str, str]) -> str:
    """``code`` with the array names of ``mapping`` replaced (see ``owner_free_names``)."""
    if not mapping:
        return code
    return _ARRAY_NAME.sub(lambda m: mapping.get(m.group(0), m.group(0)), code)


_CFLAGS_LOCK = threading.Lock()


@contextlib.contextmanager
def no_debug_info(compiler):
    """Within the block, ``$CFLAGS`` ends in ``-g0``: setuptools appends ``$CFLAGS`` to
    Python's own flags, whose ``-g`` it overrides (see :func:`cython_code_object_class`).
    Nothing changes for ``"msvc"``, or where the user's own ``$CFLAGS`` asks for ``-g``.
    ``$CFLAGS`` is restored after the block."""
    if str(compiler).lower() == "msvc":
        yield
        return
    with _CFLAGS_LOCK:  # read and restored by one thread at a time
        before = os.environ.get("CFLAGS")
        if before and any(f.startswith("-g") and f != "-g0" for f in before.split()):
            yield  # the user asked for debug information
            return
        os.environ["CFLAGS"] = f"{before} -g0" if before else "-g0"
        try:
            yield
        finally:
            if before is None:
                os.environ.pop("CFLAGS", None)
            else:
                os.environ["CFLAGS"] = before


@functools.cache
def cython_code_object_class() -> type:
    """Brian2's Cython code object, cached under its compiler flags as well as its code,
    and compiled once for every group with the same code up to the group's name.

    **Flags.** Brian2 keeps a compiled Cython module under a digest of its code and of the
    Python, Cython, NumPy and ``CC``/``CXX`` in use, but not of the compiler flags. A module
    compiled once with other flags (``-O3``, or the ``-O0`` that :class:`RuntimeRunner`'s
    ``quick_compile`` set before) was then loaded for every later run: on one machine the
    EB and FB ran code compiled at ``-O3`` by an earlier version, on a new one at ``-O0``.
    Under ``-ffast-math`` the two need not compute the same numbers, and they did not: the
    arena's EB bearings, and so its trials, depended on which process had compiled the
    module first. This class adds the flags to the code as a comment, so that code
    compiled with other flags is another module.

    **No debug information.** Python's own ``CFLAGS`` (``sysconfig``) carry ``-g``, and
    setuptools compiles every Cython module with them: the compiler wrote debug
    information nobody reads, at a cost that ``python benchmarks/arena_compile.py
    --debug-info`` measures. GCC's code does not depend on ``-g`` (``-fcompare-debug``
    checks exactly this), and that command also compares the modules' ``.text`` sections
    with and without it. So the compile runs with ``-g0`` at the end of ``$CFLAGS``
    (:func:`no_debug_info`), not among the code object's flags: Cython writes those into
    the C++ file it generates, and the extra line would move the C line numbers it keeps
    for tracebacks. The flags in the code are those of before, so a module compiled
    before keeps its name and is loaded as it was.

    **Names.** The EB's E-PG and P-EN groups, and the FB's three groups, generate the same
    reset, threshold and spike-queue code apart from their names; so do their synapses.
    Each was compiled on its own: 49 modules in the arena's first run (one of them Brian2's
    test of the Cython target), 22 with this class. The code objects rename their arrays
    (``owner_free_names``) in their code and in their namespace, the same renaming for every
    block, so code that differed only in the names is one module. The arithmetic is the
    same code; only identifiers differ.
    """
    from brian2.codegen.runtime.cython_rt import CythonCodeObject
    from brian2.codegen.runtime.cython_rt.extension_manager import cython_extension_manager

    class EngineCythonCodeObject(CythonCodeObject):
        """Brian2's CythonCodeObject, its modules cached under their flags too, and
        shared by code that differs only in its owner's name."""

        #: Its call is Brian2's (renamed arguments aside): a kept run may call its
        #: compiled blocks directly (``cx_bodysize.engine.network._direct_step``).
        calls_as_brian2 = True

        def variables_to_namespace(self):
            super().variables_to_namespace()
            code = "\n".join(getattr(self.code, block, "") or "" for block in _BLOCKS)
            self._renamed = owner_free_names(code, self.namespace.keys())
            if self._renamed:
                get = self._renamed.get
                self.namespace = {get(k, k): v for k, v in self.namespace.items()}
                self.nonconstant_values = [(get(k, k), f) for k, f in self.nonconstant_values]

        def __call__(self, **kwds):
            # CodeObject.__call__ of Brian2 2.9 (called every time step, so not wrapped),
            # with the names of ``kwds`` renamed as the namespace's.
            self.update_namespace()
            if kwds:
                get = self._renamed.get
                self.namespace.update({get(k, k): v for k, v in kwds.items()})
            return self.run()

        def compile_block(self, block):
            code = getattr(self.code, block, "").strip()
            if not code or "EMPTY_CODE_BLOCK" in code:
                return None
            code = rename(code, self._renamed)
            # The same call as CythonCodeObject.compile_block (Brian2 2.9), with the flags
            # in the code that Brian2 digests.
            flags = " ".join(map(str, [self.compiler, *self.extra_compile_args]))
            with no_debug_info(self.compiler):
                return cython_extension_manager.create_extension(
                    f"{code}\n# cx_bodysize: compiled with {flags}\n",
                    define_macros=self.define_macros,
                    libraries=self.libraries,
                    extra_compile_args=self.extra_compile_args,
                    extra_link_args=self.extra_link_args,
                    include_dirs=self.include_dirs,
                    library_dirs=self.library_dirs,
                    runtime_library_dirs=self.runtime_library_dirs,
                    compiler=self.compiler,
                    owner_name=f"{self.owner.name}_{self.template_name}",
                    sources=self.sources,
                )

    return EngineCythonCodeObject


def check_runtime_device() -> None:
    """Raise a clear error if this session switched Brian2 to a standalone device.

    Brian2's device is global to a process: after a user's ``set_device("cpp_standalone")``
    the runtime engine's objects belong to that device and fail with an obscure
    ``BrianObjectException``.
    """
    from brian2.devices.device import RuntimeDevice, get_device

    device = get_device()
    if not isinstance(device, RuntimeDevice):
        raise RuntimeError(
            f"Brian2's device in this session is {type(device).__name__} (set_device was called), "
            "but cx_bodysize's runtime engine needs Brian2's runtime device: call "
            "brian2.set_device('runtime') first, or use engine='standalone' (it builds in a child "
            "process and leaves your device alone)"
        )


def spikes_of(monitor) -> tuple[np.ndarray, np.ndarray]:
    """(indices, times in ms) of a Brian2 SpikeMonitor, as plain arrays."""
    return np.asarray(monitor.i[:], dtype=int), np.asarray(monitor.t_[:], dtype=float) * 1e3


#: The name of the runner's stored initial state. Its own, so that a user's
#: ``network.store()`` (under ``"init"`` or any other name) after a run makes no stale
#: monitors or a mid-run clock the start of every later run.
STATE_NAME = "cx_bodysize_initial_state"
#: Entries of a Brian2 stored state that are not objects.
_STATE_KEYS = frozenset({"0_t", "_random_generator_state"})
#: Objects whose variables are records, not the model: never a user's edit.
_MONITORS = (b2.SpikeMonitor, b2.EventMonitor, b2.StateMonitor, b2.PopulationRateMonitor)


class RuntimeRunner:
    """One network on Brian2's runtime, built once, run many times.

    Parameters
    ----------
    builder : str or callable
        The circuit's builder, ``"package.module:function"`` (see
        :mod:`cx_bodysize.engine.network`), or the function itself.
    spec : mapping
        The builder's spec; ``spec["batch"]`` is the number of copies, if it has one.
    codeobj_class : type
        Brian2's runtime code-object class (:func:`cx_bodysize.engine.codeobj_class`).
    quick_compile : bool
        For a network stepped in many short runs from Python (the EB and FB): its Cython
        code objects are compiled at ``-O1`` in place of ``-O3``. The arena's runs are about
        as fast as at ``-O3`` and the compile takes less time; at ``-O0`` it took less
        still, but the runs were slower (``python benchmarks/arena_compile.py`` measures the
        three; docs/performance.md gives the figures). Not for networks with long runs of
        many neurons, such as the PB network's batches (``benchmarks/quick_compile.py``).
        Brian2's preferences are set only while this network's code is made, and restored
        after; the flags are part of the modules' cache key
        (:func:`cython_code_object_class`).

    Attributes
    ----------
    built : Built
        What the builder returned: the network, its inputs, monitors and objects.

    Notes
    -----
    Each run starts from the stored state, so a value set on the network's objects between
    runs would be undone by the reset. After :meth:`track_edits` (called when the objects
    are handed to a user) the reset keeps it: every variable of the groups and synapses
    (a parameter, a state variable, a synaptic weight) that differs from its value at the
    end of the last run was set by the user; it is set again after the restore, and the
    state is stored again with it, so this and every later run start with it. A change a
    reset cannot keep (synapses added or removed, a clock's ``dt``) raises
    :class:`UnkeptEditError`, saying what to do instead.
    """

    def __init__(
        self, builder, spec: Mapping, codeobj_class: type, *, quick_compile: bool = False
    ) -> None:
        check_runtime_device()
        fn = load_builder(builder) if isinstance(builder, str) else builder
        self.spec = spec
        self.batch = int(spec.get("batch", 1))
        self.quick_compile = bool(quick_compile)
        with self._compile_flags():
            self.built: Built = fn(spec, codeobj_class)
        self._stop_early = False
        b = self.built
        if b.stop_on is not None:
            monitor = b.monitors[b.stop_on]
            net = b.network

            # Checked every millisecond of network time: with stop_early, the run ends at
            # the end of the millisecond in which the monitored group has fired.
            def _stop_when_fired():
                if self._stop_early and monitor.num_spikes:
                    net.stop()

            net.add(
                b2.NetworkOperation(
                    _stop_when_fired,
                    clock=b2.Clock(1 * b2.ms, name="engine_stop_clock"),
                    name="engine_stop",
                )
            )
        b.network.store(STATE_NAME)
        #: The network's objects when its state was stored (`reset` compares).
        self._stored_names = frozenset(obj.name for obj in b.network.objects)
        #: With `track_edits`: the editable values at the end of the last run (or when the
        #: tracking began), which `reset` compares with the values then.
        self._after_run: dict[tuple[str, str], tuple[np.ndarray, Any]] | None = None
        self._kept_edits = False

    def track_edits(self) -> None:
        """From now on, keep what a user sets on this network's objects between runs (see
        the class's Notes). Costs a copy of the groups' variables per run."""
        if self._after_run is None:
            self._after_run = self._editable_values()

    def edited(self) -> bool:
        """Whether a user has changed the network's objects (kept, or to keep at the next
        reset) since :meth:`track_edits`; raises :class:`UnkeptEditError` as a run would."""
        if self._after_run is None:
            return False
        return self._kept_edits or bool(self._user_edits())

    def _editable_values(self, copy: bool = True) -> dict[tuple[str, str], tuple[np.ndarray, Any]]:
        """(object name, variable) -> (its value, a copy with ``copy``; the variable), for
        every variable a user may set on the network's groups and synapses (not the
        per-run inputs, which each run sets), and each clock's ``dt``."""
        from brian2.core.variables import ArrayVariable

        inputs = {(group.name, var) for group, var in self.built.inputs.values()}
        out = {}
        objects = [o for o in self.built.network.objects if isinstance(o, b2.Group)]
        for obj in objects:
            if isinstance(obj, _MONITORS):
                continue
            for name, var in obj.variables.items():
                if (
                    not isinstance(var, ArrayVariable)
                    or var.read_only
                    or var.owner is None
                    or var.owner.name != obj.name
                    or (obj.name, name) in inputs
                ):
                    continue
                value = var.get_value()
                out[(obj.name, name)] = (value.copy() if copy else value, var)
        for clock in {obj.clock for obj in objects}:
            var = clock.variables["dt"]
            out[(clock.name, "dt")] = (var.get_value().copy(), var)
        return out

    def _user_edits(self) -> dict[tuple[str, str], tuple[np.ndarray, Any]]:
        """The values a user set since the last run (see ``track_edits``), by variable."""
        now = self._editable_values(copy=False)  # compared; only the edits are copied
        clocks = {obj.clock.name for obj in self.built.network.objects}
        edits = {}
        for key, (value, var) in now.items():
            before = self._after_run.get(key)
            if before is None:  # an object added since: its state is stored as it is
                continue
            old = before[0]
            if value.shape != old.shape:
                owner, name = key
                raise UnkeptEditError(
                    f"{owner} has {value.size} synapses now, {old.size} at the end of the last "
                    "run: the runtime engine's reset (Network.restore) cannot keep synapses "
                    "added or removed. Change the connectivity in the circuit's builder (the "
                    "PB's weights and its size: ParallaxParams(n=..., w_exc=..., ...)), or run "
                    "a network of your own with brian2.Network.run"
                )
            if value.tobytes() != old.tobytes():  # bit for bit (NaN included)
                if key[0] in clocks:
                    raise UnkeptEditError(
                        f"{key[0]}.dt was changed to {value.item()!r} s: the runtime engine "
                        "cannot keep a clock's dt across its reset; give the time step to "
                        "the parameters instead (ParallaxParams(dt_ms=...))"
                    )
                edits[key] = (value.copy(), var)  # the restore writes into `value`
        return edits

    @property
    def input_names(self) -> tuple[str, ...]:
        """The names of the per-run inputs."""
        return tuple(self.built.inputs)

    def set_inputs(self, inputs: Mapping[str, Any]) -> None:
        """Write per-run input values into the network's variables.

        Values are in SI base units, or Brian2 quantities (taken in their SI value, as
        Brian2 stores them; the circuit vouches for the unit).
        """
        for name, values in inputs.items():
            try:
                group, var = self.built.inputs[name]
            except KeyError:
                raise ValueError(
                    f"unknown run input {name!r}; this network takes {list(self.built.inputs)}"
                ) from None
            group.variables[var].set_value(np.asarray(values))

    def reset(self) -> None:
        """Back to the stored initial state (clock, state variables, monitors).

        The network may have changed since its state was stored: objects a user added (a
        ``StateMonitor``) join the stored state as they are (the others are restored, then
        the state is stored again with the new objects in it, so that each run starts them
        afresh too), and objects removed leave it.
        """
        net = self.built.network
        edits = {} if self._after_run is None else self._user_edits()
        if {obj.name for obj in net.objects} != self._stored_names:
            self._store_changed_network()
        else:
            net.restore(STATE_NAME)
        if edits:
            for value, var in edits.values():
                var.set_value(value)
            net.store(STATE_NAME)
            self._kept_edits = True

    def _store_changed_network(self) -> None:
        """Restore the objects that were stored, then store again with the network as it is."""
        from brian2.core.network import _get_all_objects

        net = self.built.network
        present = _get_all_objects(net.objects)
        names = {obj.name for obj in present} | {obj.clock.name for obj in present}
        stored = {
            k: v for k, v in net._stored_state[STATE_NAME].items() if k in names or k in _STATE_KEYS
        }
        net._stored_state[STATE_NAME] = stored
        # Objects without a state of their own (a NetworkOperation) are never stored.
        extra = [
            obj
            for obj in net.objects
            if obj.name not in stored and hasattr(obj, "_restore_from_full_state")
        ]
        net.remove(*extra)
        net.restore(STATE_NAME)
        net.add(*extra)
        net.store(STATE_NAME)
        self._stored_names = frozenset(obj.name for obj in net.objects)

    def run(
        self,
        inputs: Mapping[str, Any] | None = None,
        *,
        duration=None,
        reset: bool = True,
        stop_early: bool = False,
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """One run: reset (unless ``reset=False``), set the inputs, run, read the monitors.

        Parameters
        ----------
        inputs : mapping, optional
            Values of the per-run inputs, SI base units.
        duration : brian2.Quantity, optional
            Run length (default: the builder's ``duration``).
        reset : bool
            Restore the initial state first.
        stop_early : bool
            End the run once the ``stop_on`` monitor has recorded a spike.

        Returns
        -------
        dict of str -> (ndarray of int, ndarray of float)
            Each monitor's (indices, times in ms), cumulated since the last reset.
        """
        b = self.built
        if reset:
            self.reset()
        self._stop_early = bool(stop_early)
        self.set_inputs(inputs or {})
        with self._compile_flags():
            run_network(b.network, b.duration if duration is None else duration)
        if self._after_run is not None:
            self._after_run = self._editable_values()
        return {key: spikes_of(m) for key, m in b.monitors.items()}

    @contextlib.contextmanager
    def _compile_flags(self):
        """Brian2's C++ flags for the code this network makes now (see ``quick_compile``)."""
        if not self.quick_compile:
            yield
            return
        pref = b2.prefs.codegen.cpp
        before = list(pref.extra_compile_args_gcc)
        pref.extra_compile_args_gcc = [a for a in before if not a.startswith("-O")] + ["-O1"]
        try:
            yield
        finally:
            pref.extra_compile_args_gcc = before
