"""Several output neurons on one PB: the readout, the model, the n-step plan's inputs."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.engine import select
from cx_bodysize.model import DEFAULT_PB_PARAMS, BodySizeModel, MultiDecision, MultiOutputModel
from cx_bodysize.output import DecisionNeuron, DecisionParams, OutputNeurons, check_names
from cx_bodysize.pb import ParallaxNetwork
from cx_bodysize.plasticity import Outcome

NAMES = ("steps0", "steps1", "steps2", "steps3")
V_TH = np.array([3.0, 2.2, 1.4, 0.6])
ENGINES = ["cython", "numpy"] + (["standalone"] if select.compiler_available() else [])


@pytest.fixture(scope="module")
def grid():
    a, b, _ = accuracy_grid(AccuracyConfig(n=60), seed=3)
    return a, b


@pytest.fixture(scope="module")
def fired(grid):
    """Per engine: the four outputs' decisions on the grid, and one neuron's at each V_th."""
    a, b = grid
    out = {}
    for engine in ENGINES:
        multi = ParallaxNetwork(DEFAULT_PB_PARAMS, engine=engine, readout=OutputNeurons(NAMES))
        single = ParallaxNetwork(DEFAULT_PB_PARAMS, engine=engine, readout=DecisionNeuron())
        out[engine] = (
            multi.run_batch(a, b, v_th=V_TH).readout["fired"],
            np.stack([single.run_batch(a, b, v_th=v).readout["fired"] for v in V_TH], axis=1),
        )
    return out


@pytest.mark.parametrize("engine", ENGINES)
def test_each_output_decides_as_a_single_decision_neuron_at_its_v_th(fired, engine):
    multi, single = fired[engine]
    assert multi.shape == single.shape == (60, 4)
    np.testing.assert_array_equal(multi, single)
    # The decisions come from the spikes: a lower V_th fires for more of the grid.
    assert list(multi.sum(axis=0)) == sorted(multi.sum(axis=0))
    assert multi[:, 0].sum() < multi[:, -1].sum()


def test_one_output_neuron_is_the_decision_neuron_spike_for_spike(grid):
    """A one-neuron MultiOutputModel decides as BodySizeModel, single decisions on the
    default engine: the same winner, firing and output spike times at each V_th (the ground
    for making BodySizeModel the one-neuron case, issue 27). Catches a readout whose
    equations, drive or threshold differ from the decision neuron's."""
    a, b = grid
    single = BodySizeModel(seed=0, stop_early=False)
    multi = MultiOutputModel(("reach",), seed=0)
    fired = 0
    for v in (0.5, 2.0, 3.5):
        single.v_th, multi.v_th["reach"] = v, v
        for alpha, beta in zip(a[::4], b[::4], strict=True):
            d1, d2 = single.decide(alpha, beta, explore=False), multi.decide(alpha, beta)
            assert d1.winner == d2.winner
            assert d1.fired == d2.fired["reach"]
            np.testing.assert_array_equal(d1.output_spikes, d2.output_spikes["reach"])
            fired += d1.fired
    assert 0 < fired < 3 * len(a[::4])  # both branches are compared


def test_the_engines_agree_on_several_outputs(fired):
    ref = fired["cython"][0]
    for engine, (multi, _) in fired.items():
        assert np.mean(multi == ref) >= 0.99, engine


def test_one_output_with_its_own_stronger_drive_fires_for_more(grid):
    a, b = grid
    readout = OutputNeurons(
        ("plain", "strong"), [DecisionParams(), DecisionParams(drive_offset=2.0)]
    )
    net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine="numpy", readout=readout)
    f = net.run_batch(a, b, v_th=[2.0, 2.0]).readout["fired"]
    assert f[:, 1].sum() > f[:, 0].sum()
    assert np.all(f[:, 0] <= f[:, 1])


def test_a_single_estimate_of_several_outputs_runs_the_whole_window():
    net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine="numpy", readout=OutputNeurons(NAMES))
    est = net.estimate(0.7, 0.9, v_th=[2.0, 1.5, 1.0, 0.5], stop_early=True)
    r = est.readout
    assert r["fired"].shape == (1, 4) and r["spike_times_ms"].shape == (1, 4)
    # Every neuron that fired was recorded to the end: no stop at the first output spike.
    assert r["fired"][0].all()
    first = r["first_spike_ms"][0]
    assert first.max() > first.min() + 1.0  # the last to fire was reached after the first
    assert r["n_spikes"][0][np.argmin(first)] > 1


@pytest.mark.parametrize(
    "names, error, match",
    [
        ((), ValueError, "names must name at least one output neuron, got ()"),
        (("a", "a"), ValueError, "names must be unique, got 'a' twice"),
        (("a", ""), ValueError, "names must hold non-empty strings, got ''"),
        (("a b",), ValueError, "names must hold Python identifiers (letters, digits and _, "),
        (
            ("a\x00b",),
            ValueError,
            "names must hold Python identifiers (letters, digits and _, not starting with a "
            "digit; no spaces, NUL or '/'), got 'a\\x00b'",
        ),
        (("../x",), ValueError, "names must hold Python identifiers"),
        (("steps/0",), ValueError, "names must hold Python identifiers"),
        (("0steps",), ValueError, "names must hold Python identifiers"),
        (("x" * 65,), ValueError, "names must hold names of at most 64 characters, got 'xxx"),
        (
            tuple(f"n{i}" for i in range(1001)),
            ValueError,
            "names must name at most 1000 output neurons, got 1001",
        ),
        ("abc", TypeError, "names must be a sequence of strings, got 'abc'"),
        (b"ab", TypeError, "names must be a sequence of strings, got b'ab'"),
        ((1, 2), TypeError, "names must hold non-empty strings, got 1"),
    ],
)
def test_bad_neuron_names_are_refused(names, error, match):
    with pytest.raises(error, match="^OutputNeurons." + re.escape(match)):
        OutputNeurons(names)
    with pytest.raises(error, match="^MultiOutputModel." + re.escape(match)):
        MultiOutputModel(names)


def test_the_names_the_package_uses_are_identifiers():
    from robot_bridge.experiments.gap_robot import PASSABLE
    from robot_bridge.experiments.plan import neuron_names

    for names in ((PASSABLE,), ("reach",), neuron_names(0), neuron_names(12), ("x" * 64,)):
        assert MultiOutputModel(names).names == tuple(names)
        assert check_names(names) == tuple(names)


def test_bad_v_th_shapes_and_params_are_refused():
    readout = OutputNeurons(NAMES)
    with pytest.raises(ValueError, match="one value per output neuron"):
        readout.inputs(batch=1, v_th=[1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        readout.inputs(batch=1, v_th=[1.0, 2.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="one DecisionParams or one per neuron"):
        OutputNeurons(NAMES, [DecisionParams()] * 3)
    with pytest.raises(ValueError, match="exactly the output neurons"):
        MultiOutputModel(NAMES, decision_params={"steps0": DecisionParams()})


def test_each_neuron_learns_only_from_its_own_outcomes():
    model = MultiOutputModel(NAMES, engine="numpy", seed=0)
    d = model.decide(0.7, 0.9)  # V_th 0: every neuron fires
    assert all(d.fired.values()) and d.first_fired() == "steps0"
    assert model.learn("steps2", d, attempted=True, success=False) is Outcome.INCORRECT_ATTEMPT
    assert model.v_th == {"steps0": 0.0, "steps1": 0.0, "steps2": 0.1, "steps3": 0.0}
    assert model.trials["steps2"] == 1 and model.trials["steps0"] == 0
    with pytest.raises(ValueError, match="no output neuron 'steps9'"):
        model.learn("steps9", d, attempted=True, success=False)


def _decision(fired):
    """A MultiDecision as decide() returns it, without running the network."""
    return MultiDecision(
        0.7, 0.9, 2.0, 10, NAMES, dict(zip(NAMES, fired, strict=True)), {}, {}, None
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"attempted": "no", "success": None},
            "MultiOutputModel.learn.attempted must be True or False, got 'no'",
        ),
        (
            {"attempted": 1, "success": True},
            "MultiOutputModel.learn.attempted must be True or False, got 1",
        ),
        (
            {"attempted": True, "success": "yes"},
            "MultiOutputModel.learn.success must be True, False or None, got 'yes'",
        ),
    ],
)
def test_learn_gives_attempted_and_success_no_truthiness(kwargs, match):
    model = MultiOutputModel(NAMES, engine="numpy")
    with pytest.raises(TypeError, match="^" + re.escape(match) + "$"):
        model.learn("steps1", _decision([False] * 4), **kwargs)
    assert model.v_th["steps1"] == 0.0 and model.trials["steps1"] == 0


def test_learn_takes_numpy_bools_and_refuses_what_does_not_fit():
    model = MultiOutputModel(NAMES, engine="numpy")
    silent = _decision([False] * 4)
    out = model.learn("steps1", silent, attempted=np.bool_(True), success=np.bool_(True))
    assert out is Outcome.INCORRECT_GIVE_UP and model.v_th["steps1"] == pytest.approx(-0.1)
    with pytest.raises(
        ValueError, match=re.escape("classify.success must be None without an attempt")
    ):
        model.learn("steps1", silent, attempted=False, success=True)
    with pytest.raises(TypeError, match="an output-neuron name must be a string, got"):
        model.learn(["steps1"], silent, attempted=False, success=None)
    with pytest.raises(TypeError, match="^MultiOutputModel.learn.decision must be a MultiDecision"):
        model.learn("steps1", "d", attempted=False, success=None)
    assert model.trials["steps1"] == 1


def test_boundaries_follow_each_v_th():
    model = MultiOutputModel(NAMES, engine="numpy")
    model.v_th = dict(zip(NAMES, V_TH, strict=True))
    k = model.boundary_k()
    assert [k[n] for n in NAMES] == sorted(k[n] for n in NAMES)
    single = BodySizeModel(engine="numpy")
    assert k["steps0"] == single.boundary_k(v_th=3.0)


def test_a_model_of_several_outputs_saves_and_loads_and_one_neuron_files_still_load(tmp_path):
    model = MultiOutputModel(NAMES, engine="numpy", seed=4)
    model.v_th = dict(zip(NAMES, V_TH.tolist(), strict=True))
    model.trials["steps1"] = 7
    model.rng.random()
    path = model.save(tmp_path / "multi.json")
    back = MultiOutputModel.load(path, names=NAMES)
    assert back.v_th == model.v_th and back.trials == model.trials
    assert back.rng.random() == model.rng.random()
    with pytest.raises(ValueError, match="holds the output neurons"):
        MultiOutputModel.load(path, names=("steps0", "steps1"))
    one = BodySizeModel(engine="numpy", seed=1)
    one.v_th = 2.5
    single = MultiOutputModel.load(one.save(tmp_path / "one.json"))
    assert single.names == ("reach",) and single.v_th == {"reach": 2.5}
    with pytest.raises(ValueError, match=r"holds the output neurons \['reach'\]"):
        MultiOutputModel.load(tmp_path / "one.json", names=NAMES)
    assert BodySizeModel.load(tmp_path / "one.json").v_th == 2.5
    with pytest.raises(ValueError, match="holds the output neurons .*; a BodySizeModel has one"):
        BodySizeModel.load(path)


def test_a_model_with_a_nan_threshold_is_not_saved(tmp_path):
    model = MultiOutputModel(NAMES, engine="numpy")
    model.v_th["steps1"] = math.nan
    with pytest.raises(ValueError, match="steps1"):
        model.save(tmp_path / "bad.json")
    assert not (tmp_path / "bad.json").exists()
