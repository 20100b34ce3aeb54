"""The gap-climbing findings of Pick & Strauss (2005) on the body-size circuit, three seeds.

Each seed runs the default experiment (five populations of 40 flies, ~20-30 s); the three
runs are shared by all tests of this module.
"""

import numpy as np
import pytest

from cx_bodysize.fly import GapConfig, run_gap

pytestmark = pytest.mark.slow

SEEDS = (0, 1, 2)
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
def test_failures_peak_at_the_widest_crossable_gap(runs, seed, name):
    gaps, _, failures = _arrays(runs[seed]["conditions"][name])
    crossable = gaps[_limit(name).success_probability(gaps) >= 0.5]
    peak = gaps[np.argmax(failures)]
    assert failures.max() > 0
    assert abs(peak - crossable.max()) <= 0.5 + 1e-9


def _insurmountable_rate(c, limit_mm):
    gaps, rate, _ = _arrays(c)
    return rate[gaps > limit_mm].mean()


@pytest.mark.parametrize("seed", SEEDS)
def test_no_body_size_model_when_dark_reared(runs, seed):
    c = runs[seed]["conditions"]
    bs, bl = c["dark_small"]["boundary_mm"], c["dark_large"]["boundary_mm"]
    assert abs(bl - bs) <= 0.03 * (bl + bs) / 2
    limit = _limit("dark_small").limit_mm
    assert _insurmountable_rate(c["dark_small"], limit) > _insurmountable_rate(
        c["light_small"], limit
    )
    # They overestimate their size: both boundaries lie beyond the large flies' limit.
    assert min(bs, bl) > _limit("dark_large").limit_mm


@pytest.mark.parametrize("seed", SEEDS)
def test_pb_blocked_behaves_like_dark_rearing(runs, seed):
    c = runs[seed]["conditions"]
    dark = (c["dark_small"]["boundary_mm"] + c["dark_large"]["boundary_mm"]) / 2
    assert abs(c["pb_blocked"]["boundary_mm"] - dark) <= 0.03 * dark
    light = (
        c["light_small"]["boundary_mm"]
        if CONFIG.pb_blocked_size == "small"
        else c["light_large"]["boundary_mm"]
    )
    assert c["pb_blocked"]["boundary_mm"] > light
    limit = CONFIG.fly.with_body_length(CONFIG.body_mm("pb")).limit_mm
    assert _insurmountable_rate(c["pb_blocked"], limit) > _insurmountable_rate(
        c["light_small"], limit
    )
