"""The fly, its gap arena, its rearing and the gap experiment's plumbing (fast tests).

The behaviour of whole populations (the findings of Pick & Strauss 2005) is in
``test_fly_experiment.py``.
"""

import csv
import json
import math

import numpy as np
import pytest

from cx_bodysize import parallax_ratio
from cx_bodysize.fly import (
    CONDITIONS,
    DevelopmentParams,
    FlyBrain,
    FlyParams,
    GapArena,
    GapConfig,
    Rearing,
    boundary_from_trials,
    develop,
    run_gap,
)
from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.plasticity import PlasticityParams


@pytest.fixture(scope="module")
def brain():
    return FlyBrain()


# -- the fly ----------------------------------------------------------------------------
def test_standard_fly_crosses_just_over_4_mm():
    fly = FlyParams(body_length_mm=2.5)
    assert 4.0 < fly.limit_mm < 4.5
    p = fly.success_probability(np.array([3.0, fly.limit_mm, 5.5]))
    assert p[0] > 0.95 and abs(p[1] - 0.5) < 1e-12 and p[2] < 0.05


def test_crossing_probability_falls_smoothly_and_scales_with_size():
    gaps = np.linspace(1.0, 6.0, 101)
    small, large = FlyParams(body_length_mm=2.33), FlyParams(body_length_mm=2.67)
    ps, pl = small.success_probability(gaps), large.success_probability(gaps)
    assert np.all(np.diff(ps) < 0) and np.all(np.diff(pl) < 0)
    assert np.max(np.abs(np.diff(ps))) < 0.1  # no step: at most 0.1 per 0.05 mm
    assert np.all(pl >= ps)
    assert large.limit_mm / small.limit_mm == pytest.approx(2.67 / 2.33)


def test_parallax_baseline_does_not_scale_with_body_size():
    fly = FlyParams()
    assert fly.with_body_length(2.0).baseline_mm == fly.with_body_length(3.0).baseline_mm
    assert fly.baseline_mm == pytest.approx(fly.walking_speed_mm_s * fly.integration_time_s)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"body_length_mm": -1.0}, "body_length_mm"),
        ({"walking_speed_mm_s": float("nan")}, "walking_speed_mm_s"),
        ({"integration_time_s": 3.0}, "integration_time_s"),
        ({"speed_cv": 0.9}, "speed_cv"),
        ({"limit_body_lengths": 0}, "limit_body_lengths"),
        ({"limit_width_body_lengths": "wide"}, "limit_width_body_lengths"),
    ],
)
def test_fly_params_reject_bad_values(kw, field):
    with pytest.raises(ValueError, match=field):
        FlyParams(**kw)


# -- the arena --------------------------------------------------------------------------
def test_walking_parallax_gives_eq1_distance():
    arena = GapArena()
    gaps = np.array([0.5, 1.0, 2.7, 4.0, 6.0])
    e = np.array([0.8, 1.2, 1.2, 1.5, 1.1])
    alpha, beta = arena.angles(gaps, e)
    assert np.all(beta > alpha)
    k = [parallax_ratio(a, b) for a, b in zip(alpha, beta, strict=True)]
    np.testing.assert_allclose(k, arena.k(gaps, e), rtol=1e-10)
    np.testing.assert_allclose(arena.gap_for_k(arena.k(gaps, e), e), gaps, rtol=1e-10)


def test_tested_gaps_fall_inside_network_range():
    config = GapConfig()
    k = config.arena.k(np.array([config.gaps_mm[0], config.gaps_mm[-1]]), config.fly.baseline_mm)
    assert DEFAULT_PB_PARAMS.k_min <= k[0] and k[1] <= DEFAULT_PB_PARAMS.k_max
    alpha, _ = config.arena.angles(config.gaps_mm[-1], config.fly.baseline_mm)
    assert math.degrees(alpha) >= 10.0  # where the network is measured accurate


def test_arena_rejects_bad_values():
    with pytest.raises(ValueError, match="edge_offset_mm"):
        GapArena(edge_offset_mm=0.0)
    with pytest.raises(ValueError, match="gap_mm"):
        GapArena().angles(-1.0, 1.0)
    with pytest.raises(ValueError, match="baseline_mm"):
        GapArena().angles(1.0, 0.0)


# -- the circuit on the fly -------------------------------------------------------------
def test_decision_gives_up_on_far_edges_and_more_so_with_higher_threshold(brain):
    arena = GapArena()
    gaps = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0] * 2)
    v_th = np.repeat([1.0, 2.5], 6)
    fired, k = brain.decide(*arena.angles(gaps, 1.2), v_th)
    np.testing.assert_allclose(k, arena.k(gaps, 1.2), atol=0.1)
    low, high = fired[:6], fired[6:]
    assert low[0] and high[0]  # near edges: attempt
    assert not high[-1]  # far edge, high threshold: give up
    # Firing is monotone: once silent, silent for all wider gaps; the higher V_th gives up sooner.
    assert np.all(np.diff(low.astype(int)) <= 0) and np.all(np.diff(high.astype(int)) <= 0)
    assert high.sum() < low.sum()


# -- rearing ----------------------------------------------------------------------------
def _pop(n, rearing, body=2.33, seed=0):
    seqs = np.random.SeedSequence(seed).spawn(n)
    return (
        [FlyParams(body_length_mm=body)] * n,
        [rearing] * n,
        [np.random.default_rng(s) for s in seqs],
    )


def test_every_rearing_runs_the_same_development_with_its_own_deficit(brain):
    params = DevelopmentParams(trials=6, gap_lo_mm=5.5, gap_hi_mm=6.0)
    innate = params.innate_v_th_mV
    out = {}
    for rearing in Rearing:
        flies, rearings, rngs = _pop(4, rearing)
        res = develop(brain, GapArena(), flies, rearings, rngs, params)
        assert res.v_th_history.shape == (7, 4)
        assert np.all(np.isfinite(res.gap_mm)) and np.all(
            np.isfinite(res.baseline_mm)
        )  # they all walk
        out[rearing] = res
    light, dark, blocked = out[Rearing.LIGHT], out[Rearing.DARK], out[Rearing.PB_BLOCKED]
    # In the light a small fly (limit ~4 mm) fails every 5.5-6 mm attempt while its neuron
    # fires: V_th rises.
    assert np.all(light.v_th > innate)
    assert set(light.outcome.ravel()) <= {"incorrect_attempt", "correct_give_up"}
    # PB blocked: the same decisions and outcomes, but no change is kept.
    assert (
        np.isfinite(blocked.k).mean() > 0.5
    )  # the PB sees the gaps (the widest can lie beyond its range)
    assert "incorrect_attempt" in set(blocked.outcome.ravel())
    np.testing.assert_array_equal(blocked.v_th, innate)
    # In the dark no winner (k NaN): the neuron gets no drive, so at the innate V_th it is
    # silent; the failed explorations are right give-ups and change nothing.
    assert np.all(np.isnan(dark.k))
    assert not dark.fired.any()
    np.testing.assert_array_equal(dark.v_th, innate)


def test_in_the_dark_v_th_drifts_to_where_the_neuron_fires_by_itself(brain):
    # Easy gaps in the dark: a silent neuron's give-ups are wrong (the fly crosses), so V_th
    # falls, until I_A = -g_A V_th alone makes the neuron fire; then failures hold it there.
    params = DevelopmentParams(trials=40, gap_lo_mm=1.0, gap_hi_mm=6.5)
    flies, rearings, rngs = _pop(6, Rearing.DARK)
    res = develop(brain, GapArena(), flies, rearings, rngs, params)
    assert np.all(res.v_th < 0.0)
    assert res.fired.any() and "incorrect_give_up" in set(res.outcome.ravel())
    fires = brain.decide_dark(np.array([res.v_th.min() - 0.3, res.v_th.max() + 0.5]))
    assert fires.tolist() == [True, False]


def test_successful_give_ups_lower_threshold(brain):
    # Easy gaps, a threshold so high that the neuron is silent: exploring, the fly succeeds.
    plast = PlasticityParams(delta_v_th=0.2, v_th_init=4.5, explore_prob=1.0)
    params = DevelopmentParams(trials=4, gap_lo_mm=2.5, gap_hi_mm=3.0, plasticity=plast)
    flies, rearings, rngs = _pop(3, Rearing.LIGHT, body=2.67)
    res = develop(brain, GapArena(), flies, rearings, rngs, params)
    assert np.all(res.v_th < 4.5)
    assert "incorrect_give_up" in set(res.outcome.ravel())


def test_a_flys_development_does_not_depend_on_the_batch(brain):
    params = DevelopmentParams(trials=5)
    flies, rearings, _ = _pop(3, Rearing.LIGHT)
    seqs = np.random.SeedSequence(7).spawn(3)
    both = develop(
        brain, GapArena(), flies, rearings, [np.random.default_rng(s) for s in seqs], params
    )
    alone = develop(
        brain, GapArena(), flies[:1], rearings[:1], [np.random.default_rng(seqs[0])], params
    )
    np.testing.assert_array_equal(both.v_th_history[:, 0], alone.v_th_history[:, 0])
    np.testing.assert_array_equal(both.gap_mm[:, 0], alone.gap_mm[:, 0])


def test_development_rejects_bad_values(brain):
    with pytest.raises(ValueError, match="trials"):
        DevelopmentParams(trials=-1)
    with pytest.raises(ValueError, match="gap_lo_mm"):
        DevelopmentParams(gap_lo_mm=5.0, gap_hi_mm=4.0)
    with pytest.raises(ValueError, match="plasticity"):
        DevelopmentParams(plasticity=0.1)
    flies, rearings, rngs = _pop(2, Rearing.LIGHT)
    with pytest.raises(ValueError, match="one length"):
        develop(brain, GapArena(), flies, rearings[:1], rngs, DevelopmentParams(trials=1))


# -- the boundary -----------------------------------------------------------------------
def test_boundary_recovers_a_known_psychometric_curve():
    rng = np.random.default_rng(3)
    gaps = np.repeat(np.arange(1.0, 6.01, 0.5), 400)
    p = 1 / (1 + np.exp((gaps - 4.2) / 0.3))
    assert boundary_from_trials(gaps, rng.random(gaps.size) < p) == pytest.approx(4.2, abs=0.05)
    # Perfectly separated decisions: the boundary lies between the last attempt and first give-up.
    assert 3.5 < boundary_from_trials(gaps, gaps <= 3.5) < 4.0
    assert math.isnan(boundary_from_trials(gaps, np.ones(gaps.size, bool)))
    assert math.isnan(boundary_from_trials(gaps, gaps > 3.0))  # attempts rising with width
    with pytest.raises(ValueError, match="one non-zero length"):
        boundary_from_trials(gaps, gaps[:3] > 0)


# -- the experiment's plumbing ----------------------------------------------------------
@pytest.mark.parametrize(
    "kw, field",
    [
        ({"flies": 0}, "flies"),
        ({"test_trials": 1.5}, "test_trials"),
        ({"gaps_mm": (1.0, 3.0, 2.0)}, "gaps_mm"),
        ({"gaps_mm": ()}, "gaps_mm"),
        ({"gaps_mm": (1.0, -2.0)}, "gaps_mm"),
        ({"small_body_mm": 2.8}, "small_body_mm"),
        ({"body_sd_mm": -0.1}, "body_sd_mm"),
        ({"pb_blocked_size": "medium"}, "pb_blocked_size"),
        ({"fly": 2.5}, "fly"),
        ({"development": None}, "development"),
    ],
)
def test_gap_config_rejects_bad_values(kw, field):
    with pytest.raises(ValueError, match=field):
        GapConfig(**kw)


def test_run_gap_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="seed"):
        run_gap(GapConfig(), -1)
    with pytest.raises(ValueError, match="config"):
        run_gap({"flies": 3}, 0)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="folder"):
        run_gap(GapConfig(), 0, tmp_path / "file")


TINY = GapConfig(
    flies=3, test_trials=2, gaps_mm=(1.0, 3.5, 6.0), development=DevelopmentParams(trials=3)
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gap")
    return out, run_gap(TINY, 5, out)


def test_run_gap_writes_its_files_summary_last(tiny_run):
    out, summary = tiny_run
    names = (
        "attempts.csv",
        "development.csv",
        "attempt_rate.png",
        "failures.png",
        "development.png",
    )
    for name in names:
        assert (out / name).stat().st_size > 0
    last = (out / "summary.json").stat().st_mtime_ns
    assert all((out / n).stat().st_mtime_ns <= last for n in names)
    data = json.loads((out / "summary.json").read_text())
    assert data["kind"] == "gap" and data["seed"] == 5
    assert set(data["conditions"]) == set(CONDITIONS)
    for c in data["conditions"].values():
        for key in ("attempt_rate", "success_rate", "failures"):
            assert len(c[key]) == 3
        assert c["gaps_mm"] == [1.0, 3.5, 6.0]
        assert "boundary_mm" in c
        assert all(
            0 <= s <= a <= 1 for s, a in zip(c["success_rate"], c["attempt_rate"], strict=True)
        )
    assert data["conditions"] == json.loads(
        json.dumps(summary["conditions"], default=lambda x: x.tolist())
    )


def test_attempts_csv_has_one_row_per_approach(tiny_run):
    out, summary = tiny_run
    with open(out / "attempts.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(CONDITIONS) * TINY.flies * len(TINY.gaps_mm) * TINY.test_trials
    for name, c in summary["conditions"].items():
        mine = [r for r in rows if r["condition"] == name]
        for gi, gap in enumerate(TINY.gaps_mm):
            at = [r for r in mine if float(r["gap_mm"]) == gap]
            attempts = sum(r["attempt"] == "True" for r in at)
            fails = sum(r["attempt"] == "True" and r["success"] == "False" for r in at)
            assert attempts / len(at) == pytest.approx(c["attempt_rate"][gi])
            assert fails == c["failures"][gi]
            assert all(r["success"] == "" for r in at if r["attempt"] == "False")


def test_same_seed_same_result(tiny_run):
    _, summary = tiny_run
    again = run_gap(TINY, 5, figures=False)
    for name, c in summary["conditions"].items():
        np.testing.assert_array_equal(c["attempt_rate"], again["conditions"][name]["attempt_rate"])
        np.testing.assert_array_equal(c["failures"], again["conditions"][name]["failures"])
        assert c["v_th_mV_mean"] == again["conditions"][name]["v_th_mV_mean"]
