import json
import math

import pytest

from cx_bodysize import BodySizeModel, Outcome


def angles_for(k, alpha_deg=40.0):
    a = math.radians(alpha_deg)
    return a, a + math.asin(math.sin(a) / k)


@pytest.fixture(scope="module")
def shared_model():
    return BodySizeModel(seed=0)


def test_untrained_model_tries_everything(shared_model):
    m = BodySizeModel(seed=0, network=shared_model.network)  # reuse the built network
    for k in (1.5, 3.0, 5.2):
        d = m.decide(*angles_for(k))
        assert d.fired and d.reach
        assert abs(d.k - k) <= 0.1
        assert d.output_spikes.size > 0


def test_failed_attempts_raise_threshold_until_silent(shared_model):
    m = BodySizeModel(seed=0, network=shared_model.network)
    a, b = angles_for(4.0)
    for _ in range(60):
        d = m.decide(a, b, explore=False)
        if not d.fired:
            break
        assert m.learn(d, success=False) is Outcome.INCORRECT_ATTEMPT
    assert not d.fired
    assert m.v_th > 0
    # A nearer object still makes it fire: the boundary sits between.
    assert m.decide(*angles_for(2.0), explore=False).fired
    assert 3.5 < m.boundary_k() <= 4.1


def test_parameters_set_after_construction_take_effect(shared_model, tmp_path):
    """Eq. 3 and the saved file read the model's own ``plasticity`` (and a one-neuron
    model's readout its ``decision_params``), as set now, not a copy taken at construction."""
    from cx_bodysize.output import DecisionParams
    from cx_bodysize.plasticity import PlasticityParams

    m = BodySizeModel(seed=0, network=shared_model.network)
    m.plasticity = PlasticityParams(delta_v_th=0.3)
    d = m.decide(*angles_for(1.5), explore=False)
    assert d.fired
    m.learn(d, success=False)
    assert m.v_th == pytest.approx(0.3)
    assert json.loads(m.save(tmp_path / "m.json").read_text())["plasticity"]["reach"][
        "delta_v_th"
    ] == pytest.approx(0.3)
    m.decision_params = DecisionParams(g_D=5.0)
    assert m.readout.params == m.decision_params


def test_exploration_follows_silence_and_is_seeded(shared_model):
    from cx_bodysize.plasticity import PlasticityParams

    a, b = angles_for(3.0)
    runs = []
    for _ in range(2):
        m = BodySizeModel(
            plasticity=PlasticityParams(explore_prob=0.5), seed=7, network=shared_model.network
        )
        m.v_th = 10.0  # silent for every distance
        runs.append([m.decide(a, b) for _ in range(30)])
    assert all(not d.fired for d in runs[0])
    explored = [d.explore for d in runs[0]]
    assert [d.explore for d in runs[1]] == explored  # same seed, same explorations
    assert 5 <= sum(explored) <= 25  # p = 0.5 of 30
    assert all(d.reach == d.explore for d in runs[0])
    # A firing decision is never an exploration.
    m.v_th = 0.0
    assert not any(m.decide(a, b).explore for _ in range(5))


def test_learn_checks_its_inputs(shared_model):
    m = BodySizeModel(seed=0, network=shared_model.network)
    d = m.decide(*angles_for(3.0))
    with pytest.raises(ValueError, match="success"):
        m.learn(d, None)
    with pytest.raises(ValueError, match="success"):
        m.learn(d, "yes")


def _decision(fired, explore):
    """A Decision as decide() returns it, without running the network."""
    import numpy as np

    from cx_bodysize.model import Decision

    return Decision(0.7, 0.9, 2.0, 10, fired, explore, 0.0, np.array([]), None)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"explore": "no"}, r"BodySizeModel.decide.explore must be True, False or None, got 'no'"),
        ({"explore": 0}, r"BodySizeModel.decide.explore must be True, False or None, got 0"),
        (
            {"stop_early": "False"},
            r"BodySizeModel.decide.stop_early must be True, False or None, got 'False'",
        ),
    ],
)
def test_decide_gives_flags_no_truthiness(kwargs, match):
    m = BodySizeModel(seed=0, engine="numpy")
    state = m.rng.bit_generator.state
    with pytest.raises(TypeError, match=f"^{match}$"):
        m.decide(0.7, 0.9, **kwargs)
    # Refused before any work: no network built, no random draw.
    assert m._net is None and m.rng.bit_generator.state == state


@pytest.mark.parametrize("value", ["no", 1, None])
def test_a_model_takes_stop_early_as_a_bool_only(value):
    with pytest.raises(
        TypeError, match=f"^BodySizeModel.stop_early must be True or False, got {value!r}$"
    ):
        BodySizeModel(stop_early=value)


def test_learn_gives_success_no_truthiness():
    import numpy as np

    m = BodySizeModel(seed=0, engine="numpy")
    for value in ("no", 0, 1.0):
        with pytest.raises(
            TypeError,
            match=f"^BodySizeModel.learn.success must be True, False or None, got {value!r}$",
        ):
            m.learn(_decision(True, False), value)
    with pytest.raises(
        TypeError, match=r"^BodySizeModel.learn.decision must be a Decision, got 'd'"
    ):
        m.learn("d", True)
    assert (m.v_th, m.trials) == (0.0, 0)  # nothing learned from the refused calls
    # numpy's bool is a bool: a failed attempt raises V_th by dV_th.
    assert m.learn(_decision(True, False), np.bool_(False)) is Outcome.INCORRECT_ATTEMPT
    assert m.learn(_decision(False, True), np.bool_(True)) is Outcome.INCORRECT_GIVE_UP
    assert m.v_th == pytest.approx(0.0) and m.trials == 2


def test_save_load_round_trip(tmp_path, shared_model):
    m = BodySizeModel(seed=3)
    m.v_th = 1.7
    m.trials = 12
    m.rng.random()
    p = m.save(tmp_path / "model.json")
    m2 = BodySizeModel.load(p)
    assert m2.v_th == 1.7 and m2.trials == 12
    assert m2.pb_params == m.pb_params and m2.decision_params == m.decision_params
    assert m2.rng.random() == m.rng.random()


def test_load_rejects_corrupt_and_foreign_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        BodySizeModel.load(bad)
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"schema": 1, "kind": "parallax_sweep"}))
    with pytest.raises(ValueError, match="parallax_sweep"):
        BodySizeModel.load(foreign)
    p = BodySizeModel(seed=0).save(tmp_path / "m.json")
    data = json.loads(p.read_text())
    data["v_th"] = "high"
    p.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="v_th"):
        BodySizeModel.load(p)
    del data["pb_params"]
    p.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="pb_params"):
        BodySizeModel.load(p)


def test_sharing_a_network_checks_its_parameters(shared_model):
    from cx_bodysize.pb import ParallaxNetwork

    with pytest.raises(ValueError, match="network must be"):
        BodySizeModel(network=ParallaxNetwork())


def test_decide_batch_makes_the_decisions_decide_makes(shared_model):
    """One batched run gives, pair by pair, what decide() gives without exploration; a
    target out of range has the missing winner of every result, -1."""
    import numpy as np

    m = BodySizeModel(seed=0, network=shared_model.network)
    ks = [1.3, 2.2, 3.1, 4.4, 5.1, 9.0]
    pairs = [angles_for(k) for k in ks]
    alphas, betas = zip(*pairs, strict=True)
    for v_th in (0.0, 2.0):
        batch = m.decide_batch(alphas, betas, v_th=v_th)
        assert len(batch) == len(ks) and batch.v_th == v_th
        m.v_th = v_th
        singles = [m.decide(a, b, explore=False) for a, b in pairs]
        assert batch.fired.tolist() == [d.fired for d in singles]
        assert batch.winner.tolist() == [d.winner for d in singles]
        np.testing.assert_allclose(batch.k, [d.k for d in singles], equal_nan=True)
        assert np.array_equal(batch.fired, m.fires_batch(alphas, betas, v_th=v_th))
        assert np.isnan(batch.first_spike_ms[~batch.fired]).all()
        assert (batch.first_spike_ms[batch.fired] > 0).all()
    assert batch.winner[-1] == -1 and singles[-1].winner == -1 and math.isnan(batch.k[-1])
    assert json.loads(json.dumps(batch.to_dict()))["winner"] == batch.winner.tolist()
