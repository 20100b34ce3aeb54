"""The FB: steering towards the remembered bearing, and reward-learned colour preference."""

import math

import numpy as np
import pytest

from cx_bodysize.fb import FanShapedBody, FBParams

RED_BLUE = np.array([[1, 0], [0, 1]], dtype=bool)


@pytest.fixture(scope="module")
def fb():
    return FanShapedBody(seed=0)


@pytest.mark.parametrize("error_deg", [15, 30, 60, 120, 175])
def test_steering_turns_towards_the_target(fb, error_deg):
    left = fb.steer(math.radians(error_deg))
    right = fb.steer(math.radians(-error_deg))
    assert left.turn_steps > 0 and left.left_spikes > left.right_spikes
    assert right.turn_steps < 0 and right.right_spikes > right.left_spikes


def test_steering_compares_bearing_with_heading(fb):
    assert fb.steer(math.radians(100), heading_rad=math.radians(100)).turn_steps == 0
    assert fb.steer(math.radians(100), heading_rad=math.radians(40)).turn_steps > 0


def test_target_ahead_gives_no_turn_and_bigger_errors_bigger_turns(fb):
    assert fb.steer(0.0).turn_steps == 0
    steps = [fb.steer(math.radians(e)).turn_steps for e in (10, 30)]
    assert steps[0] <= steps[1]


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_steer_rejects_non_finite(fb, bad):
    with pytest.raises(ValueError, match="finite"):
        fb.steer(bad)


def _red_fraction(fb, n):
    picks = []
    for k in range(n):
        feats = RED_BLUE if k % 2 else RED_BLUE[::-1]  # red on either side
        c = fb.choose(feats)
        picks.append(c.index is not None and bool(c.features[c.index, 0]))
    return float(np.mean(picks))


def test_visual_learning_prefers_the_rewarded_colour():
    fb = FanShapedBody(seed=3)
    assert fb.weights[0] == fb.weights[1]  # neutral start
    before = _red_fraction(fb, 100)
    assert 0.35 <= before <= 0.65
    for k in range(40):
        c = fb.choose(RED_BLUE if k % 2 else RED_BLUE[::-1])
        if c.index is not None:
            fb.reinforce(c, 1.0 if c.features[c.index, 0] else 0.0)
    assert fb.weights[0] > fb.weights[1]
    assert _red_fraction(fb, 100) >= 0.9
    fb.reset()
    assert fb.weights[0] == fb.weights[1]


def test_bad_inputs_raise(fb):
    with pytest.raises(ValueError, match="shape"):
        fb.choose(np.ones((2, 3), dtype=bool))
    with pytest.raises(ValueError, match="reward"):
        fb.reinforce(fb.choose(RED_BLUE), 2.0)
    with pytest.raises(ValueError, match="w_init"):
        FBParams(w_init=2.0)
