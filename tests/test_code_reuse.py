"""Brian2 code objects kept between runs (cx_bodysize.engine.network._CodeReuse): the same
spikes as plain Brian2 runs, and fresh code objects whenever something they hold changed."""

from __future__ import annotations

import math

import brian2 as b2
import numpy as np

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
