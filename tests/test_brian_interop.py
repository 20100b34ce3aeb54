"""The PB network's Brian2 objects: reachable on the runtime, and a monitor a user adds
records each estimate without changing it."""

from __future__ import annotations

import math

import brian2 as b2
import numpy as np
import pytest

from cx_bodysize import ParallaxNetwork

ALPHA, BETA = math.radians(40.0), math.radians(52.0)


@pytest.fixture(scope="module")
def runtime_net():
    return ParallaxNetwork(engine="runtime")


def test_the_objects_are_the_networks(runtime_net):
    objs = runtime_net.brian_objects()
    assert {"network", "layer1", "layer2", "l1_l2", "l2_l2", "clock"} <= set(objs)
    assert isinstance(objs["network"], b2.Network)
    assert objs["layer2"] in objs["network"].objects
    assert len(objs["layer1"]) == len(objs["layer2"]) == runtime_net.params.n


def test_an_added_state_monitor_records_each_estimate_afresh(runtime_net):
    before = runtime_net.estimate(ALPHA, BETA)
    objs = runtime_net.brian_objects()
    w = before.winner
    mon = b2.StateMonitor(objs["layer2"], "v", record=[w - 1, w, w + 1])
    objs["network"].add(mon)
    try:
        first = runtime_net.estimate(ALPHA, BETA)
        n_samples = mon.v.shape[1]
        trace = np.asarray(mon.v[1] / b2.mV)
        second = runtime_net.estimate(ALPHA, BETA)
        # The monitor changes nothing the network decides ...
        for est in (first, second):
            assert est.winner == before.winner
            np.testing.assert_array_equal(est.layer2_spikes[1], before.layer2_spikes[1])
        # ... and starts again with each estimate: one window of samples, the same trace.
        assert n_samples == mon.v.shape[1] > 0
        assert float(mon.t[0] / b2.ms) == 0.0
        np.testing.assert_array_equal(np.asarray(mon.v[1] / b2.mV), trace)
        # The winner crosses the spike threshold (it fired), its neighbours are held down.
        assert trace.max() > np.asarray(mon.v[0] / b2.mV).max()
    finally:
        objs["network"].remove(mon)
    after = runtime_net.estimate(ALPHA, BETA)
    assert after.winner == before.winner


def test_the_compiled_engine_has_no_objects_to_give():
    with pytest.raises(ValueError, match="engine='runtime'"):
        ParallaxNetwork(engine="standalone").brian_objects()
