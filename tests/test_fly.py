"""The fly, its gap arena, its rearing and the gap experiment's plumbing (fast tests).

The behaviour of whole populations (the findings of Pick & Strauss 2005) is in
``test_fly_experiment.py``.
"""

import csv
import json
import math
from dataclasses import replace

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
    size_effect,
)
from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.plasticity import PlasticityParams


@pytest.fixture(scope="module")
def brain():
    return FlyBrain()


# -- the fly ----------------------------------------------------------------------------
def test_standard_fly_crosses_just_over_4_mm():
    """Catches body proportions that do not give Pick & Strauss's "a 2.5 mm fly crosses gaps
    of more than 4 mm": the limit comes from legs and trunk, not from a number of lengths."""
    fly = FlyParams(body_length_mm=2.5)
    assert 4.0 < fly.limit_mm < 4.5
    p = fly.success_probability(np.array([3.0, 4.0, fly.limit_mm, 5.5]))
    assert p[0] > 0.99 and p[1] > 0.8 and abs(p[2] - 0.5) < 1e-12 and p[3] < 0.01


def test_attempts_succeed_when_their_noisy_reach_spans_the_gap():
    """Catches a success probability that is not the motor noise of the body's reach: the
    simulated attempts (reach drawn per attempt) must cross as often as the probability
    says, 50% at the median reach, falling smoothly, not as a step."""
    fly = FlyParams(body_length_mm=2.33)
    rng = np.random.default_rng(101)
    gaps = np.array([3.4, 3.8, fly.reach_mm, 4.3, 4.7])
    reach = fly.attempt_reach_mm(rng.standard_normal((20000, 1)))
    made = (reach >= gaps).mean(axis=0)
    np.testing.assert_allclose(made, fly.success_probability(gaps), atol=0.015)
    assert made[2] == pytest.approx(0.5, abs=0.015)
    fine = np.linspace(1.0, 6.0, 101)
    p = fly.success_probability(fine)
    assert np.all(np.diff(p) <= 0) and np.max(np.abs(np.diff(p))) < 0.1


def test_the_crossing_limit_follows_the_legs_and_the_stretch_not_the_body_length():
    """Catches a limit defined by body length alone: at one body length, longer front or
    hind legs and a more stretchable trunk each cross wider gaps, by what they add to the
    reach; and a larger fly of the same build crosses wider gaps."""
    base = FlyParams(body_length_mm=2.5)
    longer_front = replace(base, front_leg_body_lengths=0.9)
    longer_hind = replace(base, hind_leg_body_lengths=1.05)
    stiff = replace(base, body_stretch=0.0)
    gap = base.limit_mm
    assert longer_front.success_probability(gap) > 0.9
    assert longer_hind.success_probability(gap) > 0.9
    assert stiff.success_probability(gap) < 0.3
    added = longer_front.limit_mm - base.limit_mm
    assert added == pytest.approx(base.leg_extension * 0.2 * 2.5)  # the front legs' 0.5 mm
    assert base.with_body_length(2.67).success_probability(4.3) > base.with_body_length(
        2.33
    ).success_probability(4.3)


def test_a_larger_fly_walks_faster_and_sees_a_gap_at_a_smaller_k(brain):
    """Catches a walking speed (and so a parallax baseline) that does not scale with the
    body: a larger fly's steps are longer, it covers more ground in the integration time,
    and the PB network decodes a smaller k = D/E for the same gap, by about the size ratio."""
    arena = GapArena()
    small, large = FlyParams().with_body_length(2.33), FlyParams().with_body_length(2.67)
    assert large.step_length_mm > small.step_length_mm
    assert large.walking_speed_mm_s / small.walking_speed_mm_s == pytest.approx(2.67 / 2.33)
    gaps = np.array([2.0, 3.0, 4.0, 5.0])
    ks = {}
    for fly in (small, large):
        alpha, beta = arena.angles(gaps, fly.baseline_mm, fly.eye_height_mm)
        _, ks[fly.body_length_mm] = brain.decide(alpha, beta, np.zeros(gaps.size))
    ratio = ks[2.33] / ks[2.67]
    assert np.all(ratio > 1.08) and np.all(ratio < 1.2)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"body_length_mm": -1.0}, "body_length_mm"),
        ({"front_leg_body_lengths": float("nan")}, "front_leg_body_lengths"),
        ({"integration_time_s": 3.0}, "integration_time_s"),
        ({"speed_cv": 0.9}, "speed_cv"),
        ({"leg_extension": 1.5}, "leg_extension"),
        ({"reach_cv": 0}, "reach_cv"),
        ({"step_frequency_hz": "fast"}, "step_frequency_hz"),
    ],
)
def test_fly_params_reject_bad_values(kw, field):
    with pytest.raises(ValueError, match=field):
        FlyParams(**kw)


# -- the arena --------------------------------------------------------------------------
def test_walking_parallax_gives_eq1_distance():
    """Catches angles inconsistent with Eq. 1: for eyes at any height, the PB's formula on
    the two bearings must give the far edge's true distance over the baseline walked."""
    arena = GapArena()
    gaps = np.array([0.5, 1.0, 2.7, 4.0, 6.0])
    e = np.array([0.8, 1.2, 1.2, 1.5, 1.1])
    eyes = np.array([0.0, 0.5, 0.6, 0.7, 0.3])
    alpha, beta = arena.angles(gaps, e, eyes)
    assert np.all(beta > alpha)
    k = [parallax_ratio(a, b) for a, b in zip(alpha, beta, strict=True)]
    np.testing.assert_allclose(k, arena.k(gaps, e, eyes), rtol=1e-10)
    np.testing.assert_allclose(arena.gap_for_k(arena.k(gaps, e, eyes), e, eyes), gaps, rtol=1e-10)
    d = np.sqrt(gaps**2 + arena.edge_offset_mm**2 + eyes**2)  # the eye to the corner in 3-D
    np.testing.assert_allclose(arena.k(gaps, e, eyes), d / e, rtol=1e-12)
    # Higher eyes: the corner lies farther off the walking line, at larger angles.
    a_hi, b_hi = arena.angles(gaps, e, eyes + 0.3)
    assert np.all(a_hi > alpha) and np.all(b_hi > beta)


@pytest.mark.parametrize("group", ["small", "large"])
def test_tested_gaps_fall_inside_network_range(group):
    """Catches a walk (speed x integration time) that puts a tested gap outside the PB's k
    range or at angles below 10 degrees, where the network does not resolve it."""
    config = GapConfig()
    fly = config.fly.with_body_length(config.body_mm(group))
    ends = np.array([config.gaps_mm[0], config.gaps_mm[-1]])
    k = config.arena.k(ends, fly.baseline_mm, fly.eye_height_mm)
    assert DEFAULT_PB_PARAMS.k_min <= k[0] and k[1] <= DEFAULT_PB_PARAMS.k_max
    alpha, _ = config.arena.angles(ends[1], fly.baseline_mm, fly.eye_height_mm)
    assert math.degrees(alpha) >= 10.0  # where the network is measured accurate


def test_arena_rejects_bad_values():
    with pytest.raises(ValueError, match="edge_offset_mm"):
        GapArena(edge_offset_mm=0.0)
    with pytest.raises(ValueError, match="gap_mm"):
        GapArena().angles(-1.0, 1.0)
    with pytest.raises(ValueError, match="baseline_mm"):
        GapArena().angles(1.0, 0.0)
    with pytest.raises(ValueError, match="eye_height_mm"):
        GapArena().angles(1.0, 1.0, -0.1)


# -- the circuit on the fly -------------------------------------------------------------
def test_decision_gives_up_on_far_edges_and_more_so_with_higher_threshold(brain):
    """Catches a decision neuron whose firing does not fall with the distance the PB
    decodes, or does not fall sooner for a higher V_th."""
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
def _pop(n, rearing, body=2.33, seed=100):
    seqs = np.random.SeedSequence(seed).spawn(n)
    return (
        [FlyParams(body_length_mm=body)] * n,
        [rearing] * n,
        [np.random.default_rng(s) for s in seqs],
    )


def test_light_reared_flies_learn_from_failed_attempts(brain):
    """Catches Eq. 3 not acting in the light: a small fly (limit about 4 mm) fails every
    5.5-6 mm attempt its neuron fires for, so V_th rises."""
    params = DevelopmentParams(trials=6, gap_lo_mm=5.5, gap_hi_mm=6.0)
    res = develop(brain, GapArena(), *_pop(4, Rearing.LIGHT), params)
    assert res.v_th_history.shape == (7, 4)
    assert np.all(np.isfinite(res.k))  # the PB measured every gap
    assert np.all(res.v_th > params.innate_v_th_mV)
    assert set(res.outcome.ravel()) <= {"incorrect_attempt", "correct_give_up"}


def test_development_result_explored_is_a_deprecated_alias_of_explore(brain):
    """The robot tables' name ``explore`` since 0.2.0; ``explored`` still reads, warning."""
    params = DevelopmentParams(trials=3)
    res = develop(brain, GapArena(), *_pop(2, Rearing.LIGHT), params)
    assert res.explore.shape == (3, 2) and res.explore.dtype == bool
    with pytest.warns(FutureWarning, match="explore"):
        assert res.explored is res.explore


def test_dark_reared_flies_feel_outcomes_but_learn_nothing_from_them(brain):
    """Catches Eq. 3 acting on outcomes without a PB estimate (the old dark drift, whose end
    point depended on how often the body succeeded): in the dark the PB has no winner, the
    silent neuron's give-ups on easy gaps are followed by crossings (outcomes that would
    lower V_th in the light), and yet V_th stays innate, whatever the body."""
    params = DevelopmentParams(trials=30, gap_lo_mm=1.0, gap_hi_mm=6.5)
    for body in (2.33, 2.67):
        res = develop(brain, GapArena(), *_pop(5, Rearing.DARK, body=body, seed=103), params)
        assert np.all(np.isnan(res.k)) and np.all(np.isfinite(res.baseline_mm))  # they walk
        assert "incorrect_give_up" in set(res.outcome.ravel())
        np.testing.assert_array_equal(res.v_th_history, params.innate_v_th_mV)
    # The same outcomes in the light do teach: the gate is the PB estimate, not the rearing.
    light = develop(brain, GapArena(), *_pop(5, Rearing.LIGHT, seed=103), params)
    assert np.any(light.v_th != params.innate_v_th_mV)


def test_dcreb2_flies_see_and_fail_but_keep_nothing(brain):
    """Catches a dCREB2 block that does not block consolidation: PB-blocked flies see the
    gaps and fail at the wide ones (outcomes that raise V_th in the light), yet end where
    they started."""
    params = DevelopmentParams(trials=6, gap_lo_mm=5.5, gap_hi_mm=6.0)
    res = develop(brain, GapArena(), *_pop(4, Rearing.PB_BLOCKED), params)
    assert np.isfinite(res.k).mean() > 0.5
    assert "incorrect_attempt" in set(res.outcome.ravel())
    np.testing.assert_array_equal(res.v_th, params.innate_v_th_mV)


def test_tetanus_toxin_flies_develop_as_light_reared_flies(brain):
    """Catches a test-time PB block that leaks into development: flies whose PB output is
    cut only at test learn exactly what light-reared flies with the same draws learn."""
    params = DevelopmentParams(trials=8)
    light = develop(brain, GapArena(), *_pop(3, Rearing.LIGHT, seed=104), params)
    tnt = develop(brain, GapArena(), *_pop(3, Rearing.PB_OUTPUT_BLOCKED, seed=104), params)
    np.testing.assert_array_equal(tnt.v_th_history, light.v_th_history)
    assert not Rearing.PB_OUTPUT_BLOCKED.pb_output_at_test and Rearing.LIGHT.pb_output_at_test


def test_successful_give_ups_lower_threshold(brain):
    """Catches Eq. 3 not lowering V_th after an incorrect give-up: easy gaps, a threshold
    so high that the neuron is silent; exploring, the fly succeeds."""
    plast = PlasticityParams(delta_v_th=0.2, v_th_init=4.5, explore_prob=1.0)
    params = DevelopmentParams(trials=4, gap_lo_mm=2.5, gap_hi_mm=3.0, plasticity=plast)
    res = develop(brain, GapArena(), *_pop(3, Rearing.LIGHT, body=2.67), params)
    assert np.all(res.v_th < 4.5)
    assert "incorrect_give_up" in set(res.outcome.ravel())


def test_a_flys_development_does_not_depend_on_the_batch(brain):
    """Catches generators shared between flies: a fly develops the same alone or in a batch."""
    params = DevelopmentParams(trials=5)
    flies, rearings, _ = _pop(3, Rearing.LIGHT)
    seqs = np.random.SeedSequence(107).spawn(3)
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
    """Catches a boundary fit that misplaces the 50% point of a known curve."""
    rng = np.random.default_rng(103)
    gaps = np.repeat(np.arange(1.0, 6.01, 0.5), 400)
    p = 1 / (1 + np.exp((gaps - 4.2) / 0.3))
    assert boundary_from_trials(gaps, rng.random(gaps.size) < p) == pytest.approx(4.2, abs=0.05)
    # Perfectly separated decisions: the boundary lies between the last attempt and first give-up.
    assert 3.5 < boundary_from_trials(gaps, gaps <= 3.5) < 4.0
    assert math.isnan(boundary_from_trials(gaps, np.ones(gaps.size, bool)))
    assert math.isnan(boundary_from_trials(gaps, gaps > 3.0))  # attempts rising with width
    with pytest.raises(ValueError, match="one non-zero length"):
        boundary_from_trials(gaps, gaps[:3] > 0)


def _curve(boundary_mm):
    gaps = np.arange(1.0, 6.01, 0.5)
    rate = np.clip(0.5 - (gaps - boundary_mm) / 0.5, 0, 1)  # a steep ramp through the boundary
    return {"gaps_mm": gaps, "attempt_rate": rate, "boundary_mm": boundary_mm}


def test_size_effect_measures_the_shift_between_attempt_curves():
    """Catches a size effect that is not the distance between the curves: two ramps 0.6 mm
    apart give 0.6 mm (and a ratio), curves beyond the tested gaps give about 0 and no
    ratio, whatever their extrapolated boundaries."""
    small, large = _curve(4.0), _curve(4.6)
    for c, body, limit in ((small, 2.33, 4.0), (large, 2.67, 4.6)):
        c.update(body_length_mm=body, limit_mm=limit)
    se = size_effect(small, large)
    assert se["attempt_shift_mm"] == pytest.approx(0.6, abs=1e-9)
    assert se["boundary_ratio"] == pytest.approx(4.6 / 4.0)
    far_small, far_large = _curve(8.0), _curve(9.5)
    for c in (far_small, far_large):
        c.update(body_length_mm=2.5, limit_mm=4.2)
    far = size_effect(far_small, far_large)
    assert abs(far["attempt_shift_mm"]) < 1e-9 and math.isnan(far["boundary_ratio"])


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
    return out, run_gap(TINY, 105, out)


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
    assert data["kind"] == "gap" and data["seed"] == 105
    assert set(data["conditions"]) == set(CONDITIONS)
    for c in data["conditions"].values():
        for key in ("attempt_rate", "success_rate", "failures"):
            assert len(c[key]) == 3
        assert c["gaps_mm"] == [1.0, 3.5, 6.0]
        assert "boundary_mm" in c
        assert all(
            0 <= s <= a <= 1 for s, a in zip(c["success_rate"], c["attempt_rate"], strict=True)
        )
    # The file holds the summary's numbers (to the digits the result files keep).
    _assert_close(
        data["conditions"],
        json.loads(json.dumps(summary["conditions"], default=lambda x: x.tolist())),
    )


def _assert_close(a, b):
    if isinstance(a, dict):
        assert set(a) == set(b)
        for key in a:
            _assert_close(a[key], b[key])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_close(x, y)
    elif isinstance(a, float) and not isinstance(b, str | bool):
        assert a == pytest.approx(b, rel=1e-11, abs=1e-300)
    else:
        assert a == b


def test_attempts_csv_has_one_row_per_approach(tiny_run):
    out, summary = tiny_run
    with open(out / "attempts.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(CONDITIONS) * TINY.flies * len(TINY.gaps_mm) * TINY.test_trials
    for name, c in summary["conditions"].items():
        mine = [r for r in rows if r["condition"] == name]
        for gi, gap in enumerate(TINY.gaps_mm):
            at = [r for r in mine if float(r["gap_mm"]) == gap]
            attempts = sum(r["attempted"] == "True" for r in at)
            fails = sum(r["attempted"] == "True" and r["success"] == "False" for r in at)
            assert attempts / len(at) == pytest.approx(c["attempt_rate"][gi])
            assert fails == c["failures"][gi]
            assert all(r["success"] == "" for r in at if r["attempted"] == "False")


def test_same_seed_same_result(tiny_run):
    _, summary = tiny_run
    again = run_gap(TINY, 105, figures=False)
    for name, c in summary["conditions"].items():
        np.testing.assert_array_equal(c["attempt_rate"], again["conditions"][name]["attempt_rate"])
        np.testing.assert_array_equal(c["failures"], again["conditions"][name]["failures"])
        assert c["v_th_mV_mean"] == again["conditions"][name]["v_th_mV_mean"]


def test_the_fly_page_quotes_the_defaults_it_runs():
    """Catches hand-typed prose on docs/fly.md drifting from the code: the figures its text
    quotes (flies, approaches, tested gaps, the network's k range, the innate V_th) are
    those of ``GapConfig()`` and the PB network; the results are in generated sections."""
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "fly.md").read_text()
    config = GapConfig()
    gaps = config.gaps_mm
    step = gaps[1] - gaps[0]
    k_range = f"{DEFAULT_PB_PARAMS.k_min:g}-{DEFAULT_PB_PARAMS.k_max:g}"
    for text in (
        f"{config.flies} flies per condition",
        f"{config.test_trials} approaches per fly and gap",
        f"Gaps of {gaps[0]:.1f}-{gaps[-1]:.1f} mm in {step:g} mm steps",
        f"k range\n({k_range})",
        f"V_th is {config.development.innate_v_th_mV:g} mV",
    ):
        assert text in page, f"docs/fly.md does not say {text!r}"


def test_the_fly_page_quotes_the_angle_one_network_step_resolves():
    """Catches docs/fly.md's resolution sentence drifting from the arena and the network
    (``benchmarks/fly_resolution.py``): the range it quotes is that of the default flies at
    the tested gaps, and a gap's resolved angle shrinks as the gap widens (Eq. 1's k grows
    faster with beta - alpha there), which a wrong geometry would not give."""
    from conftest import ROOT, load_script

    bench = load_script("benchmarks/fly_resolution.py")
    for deg in bench.resolution_deg().values():
        assert np.all(np.diff(deg) < 0)
    lo, hi = bench.resolution_range()
    page = " ".join((ROOT / "docs" / "fly.md").read_text(encoding="utf-8").split())
    quoted = f"a change of beta - alpha of {lo:.2f} to {hi:.1f} degrees over the tested gaps"
    assert quoted in page, f"docs/fly.md does not say {quoted!r}: reword it"
