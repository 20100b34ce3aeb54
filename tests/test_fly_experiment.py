"""The gap-climbing findings of Pick & Strauss (2005) on the body-size circuit.

The findings are measured on what each condition's development produced; three seeds of
the default experiment are shared by the tests, and two tests change the development and
see the change the mechanism predicts.
"""

import numpy as np
import pytest

from cx_bodysize.fly import DevelopmentParams, GapConfig, run_gap

pytestmark = pytest.mark.slow

SEEDS = (0, 1, 2)
TOP = GapConfig().gaps_mm[-1]
CONFIG = GapConfig()


@pytest.fixture(scope="module")
def runs():
    return {seed: run_gap(CONFIG, seed, figures=False) for seed in SEEDS}


def _arrays(c):
    return np.asarray(c["gaps_mm"]), np.asarray(c["attempt_rate"]), np.asarray(c["failures"])


def _limit(name):
    group = "small" if name.endswith("small") else "large"
    return CONFIG.fly.with_body_length(CONFIG.body_mm(group))


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", ["light_small", "light_large"])
def test_light_reared_flies_avoid_impossible_gaps(runs, seed, name):
    gaps, rate, _ = _arrays(runs[seed]["conditions"][name])
    limit = _limit(name).limit_mm
    assert np.all(rate[gaps <= 0.8 * limit] >= 0.8)
    beyond = gaps >= limit + 1.0
    assert beyond.any()
    assert np.all(rate[beyond] <= 0.1)


@pytest.mark.parametrize("seed", SEEDS)
def test_body_size_shapes_the_decision_when_light_reared(runs, seed):
    c = runs[seed]["conditions"]
    ratio = c["light_large"]["boundary_mm"] / c["light_small"]["boundary_mm"]
    assert 1.08 <= ratio <= 1.25


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", ["light_small", "light_large"])
def test_failures_peak_at_the_gap_nearest_the_crossing_limit(runs, seed, name):
    """docs/fly.md: the peak is the step nearest the 50% point of crossing, which is the
    widest gap crossed with p >= 0.5 or the next step."""
    gaps, _, failures = _arrays(runs[seed]["conditions"][name])
    crossable = gaps[_limit(name).success_probability(gaps) >= 0.5]
    peak = gaps[np.argmax(failures)]
    assert failures.max() > 0
    assert 0 <= peak - crossable.max() <= 0.5 + 1e-9


def _insurmountable_rate(c, limit_mm):
    gaps, rate, _ = _arrays(c)
    return rate[gaps > limit_mm].mean()


def _beyond(b):
    return not np.isfinite(b) or b > TOP


@pytest.mark.parametrize("seed", SEEDS)
def test_no_body_size_model_when_dark_reared(runs, seed):
    c = runs[seed]["conditions"]
    # The same V_th for small and large flies: set by the neuron, not by the body.
    assert abs(c["dark_small"]["v_th_mV_mean"] - c["dark_large"]["v_th_mV_mean"]) <= 0.1
    # They attempt gaps they cannot cross, far more than light-reared flies of their size.
    for size in ("small", "large"):
        limit = _limit(f"dark_{size}").limit_mm
        assert _insurmountable_rate(c[f"dark_{size}"], limit) >= 0.8
        assert _insurmountable_rate(c[f"dark_{size}"], limit) > _insurmountable_rate(
            c[f"light_{size}"], limit
        )
    # They overestimate their size: both boundaries lie beyond the large flies' limit.
    bs, bl = c["dark_small"]["boundary_mm"], c["dark_large"]["boundary_mm"]
    for b in (bs, bl):
        assert _beyond(b) or b > _limit("dark_large").limit_mm


@pytest.mark.parametrize("seed", SEEDS)
def test_pb_blocked_flies_keep_no_body_size_memory(runs, seed):
    c = runs[seed]["conditions"]
    assert c["pb_blocked"]["v_th_mV_mean"] == pytest.approx(CONFIG.development.innate_v_th_mV)
    light = c["light_small"] if CONFIG.pb_blocked_size == "small" else c["light_large"]
    b = c["pb_blocked"]["boundary_mm"]
    assert _beyond(b) or b > light["boundary_mm"]
    limit = CONFIG.fly.with_body_length(CONFIG.body_mm("pb")).limit_mm
    assert _insurmountable_rate(c["pb_blocked"], limit) > _insurmountable_rate(light, limit)


def test_a_short_light_rearing_leaves_flies_overestimating_their_size():
    """The mechanism predicts: fewer development rounds, V_th nearer innate, a wider boundary."""
    short = run_gap(GapConfig(flies=20, development=DevelopmentParams(trials=5)), 3, figures=False)
    full = run_gap(GapConfig(flies=20), 3, figures=False)
    for name in ("light_small", "light_large"):
        assert (
            short["conditions"][name]["boundary_mm"] > full["conditions"][name]["boundary_mm"] + 0.3
        )
        assert short["conditions"][name]["v_th_mV_mean"] < full["conditions"][name]["v_th_mV_mean"]


def test_light_reared_flies_of_another_size_learn_another_boundary():
    """The mechanism predicts: the boundary follows the body (1.7 body lengths), not a constant."""
    big = run_gap(
        GapConfig(flies=20, small_body_mm=2.9, large_body_mm=3.2, body_sd_mm=0.04), 3, figures=False
    )
    c = big["conditions"]
    for name, body in (("light_small", 2.9), ("light_large", 3.2)):
        assert c[name]["boundary_mm"] == pytest.approx(1.7 * body, rel=0.06)
