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
