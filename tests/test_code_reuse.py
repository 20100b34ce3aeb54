"""Brian2 code objects kept between runs (cx_bodysize.engine.network._CodeReuse): the same
spikes as plain Brian2 runs, and fresh code objects whenever something they hold changed."""

from __future__ import annotations

import math

import brian2 as b2
import numpy as np
import pytest

from cx_bodysize.eb import EllipsoidBody
from cx_bodysize.engine import network, plain_brian2_runs


def _eb_session(eb: EllipsoidBody) -> list:
    out = []
    for record in (
        eb.cue(math.radians(30), 300.0),
        eb.hold(200.0),
        eb.rotate(math.radians(45)),
        eb.hold(100.0),
        eb.cue(math.radians(-60), 200.0),
    ):
        out.append(record)
    i, t = eb.spikes()
    return [np.asarray(i), np.asarray(t), eb.bearing, [repr(r) for r in out]]


def test_kept_code_objects_give_the_spikes_of_plain_runs():
    before = network._CODE_REUSE.kept
    kept = _eb_session(EllipsoidBody(seed=7, engine="runtime"))
    assert network._CODE_REUSE.kept >= before + 4  # every run after the first kept them
    with plain_brian2_runs():
        plain = _eb_session(EllipsoidBody(seed=7, engine="runtime"))
    assert np.array_equal(kept[0], plain[0]) and np.array_equal(kept[1], plain[1])
    assert kept[2] == plain[2] and kept[3] == plain[3]


def test_kept_runs_step_each_object_by_its_compiled_blocks_with_the_same_spikes(monkeypatch):
    """A kept run calls the compiled blocks directly (``network._direct_step``) for every
    object of the EB, and its spikes are those of the same runs through Brian2's calls."""
    probe = EllipsoidBody(seed=7, engine="runtime")
    probe.cue(0.1, 20.0)
    runners = [o for o in probe.net.sorted_objects if hasattr(o, "create_code_objects")]
    assert runners and all(network._direct_step(o) is not None for o in runners)
    calls = []
    step = network._direct_step

    def counted(obj):
        calls.append(obj.name)
        return step(obj)

    monkeypatch.setattr(network, "_direct_step", counted)
    direct = _eb_session(EllipsoidBody(seed=7, engine="runtime"))
    assert len(calls) >= 4 * len(runners)  # each kept run stepped every object directly
    monkeypatch.setattr(network, "_DIRECT_STEPS", False)
    through = _eb_session(EllipsoidBody(seed=7, engine="runtime"))
    assert np.array_equal(direct[0], through[0]) and np.array_equal(direct[1], through[1])
    assert direct[2] == through[2] and direct[3] == through[3]


def test_an_error_in_a_directly_stepped_block_is_brian2s_error():
    from brian2.core.base import BrianObjectException

    eb = EllipsoidBody(seed=7, engine="runtime")
    eb.cue(0.1, 20.0)
    obj = next(o for o in eb.net.sorted_objects if "stateupdater" in o.name)
    step = network._direct_step(obj)
    co = obj._code_objects[0]
    saved = dict(co.namespace)
    co.namespace.clear()  # every array the block reads is gone
    try:
        with pytest.raises(BrianObjectException, match=f"code object '{co.name}'"):
            step()
    finally:
        co.namespace.update(saved)


def _tiny():
    group = b2.NeuronGroup(
        3, "dv/dt = (I0 - v)/(10*ms) : 1", threshold="v > 0.5", reset="v = 0",
        namespace={"I0": 0.8}, method="exact", name="reuse_probe",
    )  # fmt: skip
    mon = b2.SpikeMonitor(group, name="reuse_probe_spikes")
    return group, mon, b2.Network(group, mon)


def _runs(change) -> list[int]:
    group, mon, net = _tiny()
    counts = []
    for k in range(3):
        network.run_network(net, 50 * b2.ms)
        counts.append(int(mon.num_spikes))
        change(group, k)
    return counts


def test_a_changed_namespace_value_makes_new_code_objects():
    def drive_up(group, k):
        group.namespace["I0"] = 0.8 + 0.4 * (k + 1)

    with plain_brian2_runs():
        plain = _runs(drive_up)
    before = network._CODE_REUSE.kept
    assert _runs(drive_up) == plain
    assert network._CODE_REUSE.kept == before  # each run saw a new value: new code objects
    assert plain[1] - plain[0] < plain[2] - plain[1]  # the drive did change


def test_an_object_switched_on_after_a_run_gets_its_code_objects():
    def switch(group, k):
        group.thresholder["spike"].active = k != 0

    with plain_brian2_runs():
        plain = _runs(switch)
    assert _runs(switch) == plain


def test_cython_code_compiled_with_other_flags_is_another_module(tmp_path):
    """Brian2 caches a Cython module under its code, not its compiler flags; the engine's
    code objects put the flags in the code, so a module made with other flags (the EB and
    FB's -O0, or -O3) is never loaded in their place."""
    from cx_bodysize.engine import select
    from cx_bodysize.engine.runtime import cython_code_object_class

    if not select._cython_works():
        import pytest

        pytest.skip("no Cython target")
    cls = cython_code_object_class()
    assert select.codeobj_class("cython") is cls
    prefs = b2.prefs
    before = prefs["codegen.runtime.cython.cache_dir"], prefs["codegen.cpp.extra_compile_args_gcc"]

    def modules_after_a_run(opt: str) -> set[str]:
        flags = [a for a in before[1] if not a.startswith("-O")]
        prefs["codegen.cpp.extra_compile_args_gcc"] = [*flags, opt]
        group = b2.NeuronGroup(3, "dv/dt = -v / (10*ms) : 1", codeobj_class=cls, name="flagged")
        group.v = 1.0
        b2.Network(group).run(0.2 * b2.ms)
        return {p.name for p in tmp_path.glob("*.so")}

    prefs["codegen.runtime.cython.cache_dir"] = str(tmp_path)
    try:
        at_o0 = modules_after_a_run("-O0")
        assert at_o0 and modules_after_a_run("-O0") == at_o0  # the same flags: the same modules
        at_o1 = modules_after_a_run("-O1") - at_o0
        assert len(at_o1) == len(at_o0)  # other flags: as many new modules
    finally:
        prefs["codegen.runtime.cython.cache_dir"] = before[0]
        prefs["codegen.cpp.extra_compile_args_gcc"] = before[1]


def test_cython_modules_are_compiled_without_debug_information(tmp_path, monkeypatch):
    """Python's CFLAGS carry -g; the engine's modules are compiled with -g0 at the end of
    $CFLAGS (no debug information, the same code), which is restored after the compile
    and is not among the flags the module is cached under: a module compiled before keeps
    its name. A user's own -g in $CFLAGS is left as it is."""
    import os

    from cx_bodysize.engine import select
    from cx_bodysize.engine.runtime import cython_code_object_class, no_debug_info

    if not select._cython_works():
        import pytest

        pytest.skip("no Cython target")
    monkeypatch.setenv("CFLAGS", "-pipe")
    with no_debug_info("unix"):
        assert os.environ["CFLAGS"] == "-pipe -g0"
    assert os.environ["CFLAGS"] == "-pipe"
    with no_debug_info("msvc"):
        assert os.environ["CFLAGS"] == "-pipe"
    for own in ("-O2 -g", "-ggdb3"):
        monkeypatch.setenv("CFLAGS", own)
        with no_debug_info("unix"):
            assert os.environ["CFLAGS"] == own
    monkeypatch.delenv("CFLAGS")

    cls = cython_code_object_class()
    before = b2.prefs["codegen.runtime.cython.cache_dir"]
    b2.prefs["codegen.runtime.cython.cache_dir"] = str(tmp_path)
    try:
        group = b2.NeuronGroup(3, "dv/dt = -v / (11*ms) : 1", codeobj_class=cls, name="nodebug")
        group.v = 1.0
        b2.Network(group).run(0.2 * b2.ms)
    finally:
        b2.prefs["codegen.runtime.cython.cache_dir"] = before
    assert "CFLAGS" not in os.environ
    modules = list(tmp_path.glob("*.so"))
    assert modules
    for so in modules:
        assert b".debug_info" not in so.read_bytes(), so.name
    assert "-g0" not in group.state_updater.codeobj.extra_compile_args  # the cache key's


def _two_populations(cls, a: str, b: str):
    """Two groups with the same equations, a synapse each way, and their spike monitors:
    the spikes and the synapses' weights, as lists."""
    eqs = "dv/dt = (I - v) / (10*ms) : 1\nI : 1"
    g1 = b2.NeuronGroup(4, eqs, threshold="v > 0.8", reset="v = 0", codeobj_class=cls, name=a)
    g2 = b2.NeuronGroup(4, eqs, threshold="v > 0.8", reset="v = 0", codeobj_class=cls, name=b)
    g1.I = "0.9 + 0.1 * i"
    g2.I = "0.85 + 0.05 * i"
    s12 = b2.Synapses(g1, g2, "w : 1", on_pre="v_post += w", codeobj_class=cls, name=f"{a}_{b}")
    s21 = b2.Synapses(g2, g1, "w : 1", on_pre="v_post += w", codeobj_class=cls, name=f"{b}_{a}")
    s12.connect(i=[0, 1, 2, 3], j=[1, 2, 3, 0])
    s21.connect(i=[0, 1, 2, 3], j=[2, 3, 0, 1])
    s12.w = "0.05 * (i + 1)"
    s21.w = "0.03 * (j + 1)"
    m1 = b2.SpikeMonitor(g1, codeobj_class=cls)
    m2 = b2.SpikeMonitor(g2, codeobj_class=cls)
    b2.Network(g1, g2, s12, s21, m1, m2).run(30 * b2.ms)
    return [m1.i[:].tolist(), list(m1.t_[:]), m2.i[:].tolist(), list(m2.t_[:]), list(s12.w[:])]


def test_groups_that_differ_only_in_their_names_share_their_cython_modules(tmp_path):
    """The engine's Cython code objects rename the owner's arrays, so groups with the same
    equations compile one module per template, and compute what Brian2's own code objects
    compute, bit for bit."""
    from brian2.codegen.runtime.cython_rt import CythonCodeObject

    from cx_bodysize.engine import select
    from cx_bodysize.engine.runtime import cython_code_object_class

    if not select._cython_works():
        import pytest

        pytest.skip("no Cython target")
    before = b2.prefs["codegen.runtime.cython.cache_dir"]

    def modules() -> set[str]:
        return {p.name for p in tmp_path.glob("*/*.so")}

    try:
        b2.prefs["codegen.runtime.cython.cache_dir"] = str(tmp_path / "brian2")
        theirs = _two_populations(CythonCodeObject, "left", "right")
        brian2_modules = modules()
        b2.prefs["codegen.runtime.cython.cache_dir"] = str(tmp_path / "engine")
        ours = _two_populations(cython_code_object_class(), "left", "right")
        engine_modules = modules() - brian2_modules
        # other names: every module is there already
        assert _two_populations(cython_code_object_class(), "north", "south") == ours
        assert modules() - brian2_modules == engine_modules
    finally:
        b2.prefs["codegen.runtime.cython.cache_dir"] = before
    assert ours == theirs
    assert ours[0] and ours[2] and len(set(ours[4])) == 4  # both groups fired; weights set
    # the second group's reset, threshold, state update, spike queue and monitor, and the
    # second synapse's code, were compiled once for both
    assert len(engine_modules) <= len(brian2_modules) - 6, (engine_modules, brian2_modules)


def test_the_renaming_maps_only_namespace_arrays():
    from cx_bodysize.engine.runtime import owner_free_names, rename

    code = (
        "_buf__array_g_v = _namespace['_array_g_v']\n"
        "x = _num_array_g_v + len(_dynamic_array_s__synaptic_pre)\n"
        "y = _array_other_thing\n"
    )
    keys = {"_array_g_v", "_dynamic_array_s__synaptic_pre", "t"}
    mapping = owner_free_names(code, keys)
    assert mapping == {"_array_g_v": "_cxarray0_", "_dynamic_array_s__synaptic_pre": "_cxarray1_"}
    assert rename(code, mapping) == (
        "_buf__cxarray0_ = _namespace['_cxarray0_']\n"
        "x = _num_cxarray0_ + len(_cxarray1_)\n"
        "y = _array_other_thing\n"
    )
    # a code that already uses a new name keeps its own names
    assert owner_free_names(code + "_cxarray0_ = 1\n", keys) == {}
    # so does a code whose module keeps state between calls; a function's namespace is set
    # again at every call
    assert owner_free_names(code + "    global _namespace_rand_buffer\n", keys) == mapping
    assert owner_free_names(code + "    global _curbuf\n", keys) == {}
    assert owner_free_names(code + "    global _namespace_x, _curbuf\n", keys) == {}
    assert owner_free_names(code + "    global _namespace_x\n    global _curbuf\n", keys) == {}


def test_synapses_made_by_a_generator_keep_a_module_each(tmp_path):
    """``synapses_create_generator`` keeps its pending synapses in a module-level buffer
    that an error leaves filled: its code is not shared between groups."""
    from cx_bodysize.engine import select
    from cx_bodysize.engine.runtime import cython_code_object_class

    if not select._cython_works():
        import pytest

        pytest.skip("no Cython target")
    cls = cython_code_object_class()
    before = b2.prefs["codegen.runtime.cython.cache_dir"]
    b2.prefs["codegen.runtime.cython.cache_dir"] = str(tmp_path)
    try:
        group = b2.NeuronGroup(3, "v : 1", codeobj_class=cls)
        made = []
        for name in ("gen_a", "gen_b"):
            syn = b2.Synapses(group, group, codeobj_class=cls, name=name)
            syn.connect(j="i")
            made.append(({p.name for p in tmp_path.glob("*.so")}, list(syn.j[:])))
    finally:
        b2.prefs["codegen.runtime.cython.cache_dir"] = before
    (first, j_a), (both, j_b) = made
    assert j_a == j_b == [0, 1, 2]
    assert first and both - first  # the second group compiled its own module


def test_a_code_object_called_with_an_array_by_its_own_name_gets_it():
    """Brian2's ``CodeObject.__call__(**kwds)`` puts values into the namespace by their
    names; a renamed code object takes them under its new names, never leaving the code
    to read the old value."""
    from cx_bodysize.engine import select
    from cx_bodysize.engine.runtime import cython_code_object_class

    if not select._cython_works():
        import pytest

        pytest.skip("no Cython target")
    group = b2.NeuronGroup(3, "dv/dt = -v / (10*ms) : 1", codeobj_class=cython_code_object_class())
    group.v = 1.0
    b2.Network(group).run(0.1 * b2.ms)
    codeobj = group.state_updater.codeobj
    name = next(k for k in codeobj._renamed if k.endswith("_v"))
    new = codeobj._renamed[name]
    assert name not in codeobj.namespace and new in codeobj.namespace
    v_before, other = group.v[:].copy(), np.ones(3)
    codeobj(**{name: other})  # one step on `other` in place of the group's v
    assert codeobj.namespace[new] is other and name not in codeobj.namespace
    assert np.all(other < 1.0) and np.array_equal(group.v[:], v_before)
