"""The EB ring attractor: a cue starts a bump that holds its bearing, and turns shift it."""

import math

import numpy as np
import pytest

from cx_bodysize.eb import EBParams, EllipsoidBody, population_vector, wrap_angle


@pytest.fixture(scope="module")
def eb():
    return EllipsoidBody(seed=0)


def _err_deg(a, b):
    return abs(math.degrees(wrap_angle(a - b)))


def test_silent_ring_stays_silent(eb):
    eb.reset()
    assert not eb.hold(500.0).has_bump


@pytest.mark.parametrize("bearing_deg", [-180, -135, -90, -45, 0, 45, 90, 135])
def test_bump_holds_bearing_for_4_s_without_input(eb, bearing_deg):
    eb.reset()
    cue = eb.cue(math.radians(bearing_deg), 500.0)
    assert _err_deg(cue.bearing, math.radians(bearing_deg)) < 10
    held = eb.hold(4000.0)
    assert held.has_bump
    assert _err_deg(held.bearing, math.radians(bearing_deg)) < 20  # Neuser et al. 2008: >= 4 s


@pytest.mark.parametrize("start_deg, turn_deg", [(30, 90), (30, -90), (-120, 90), (150, -90)])
def test_self_rotation_shifts_bump_by_the_turn(eb, start_deg, turn_deg):
    eb.reset()
    eb.cue(math.radians(start_deg), 500.0)
    before = eb.hold(200.0)
    after = eb.rotate(math.radians(turn_deg))
    moved = math.degrees(wrap_angle(after.bearing - before.bearing))
    # The robot turned left by turn_deg, so the target's bearing moved by -turn_deg.
    assert abs(moved + turn_deg) < 15


def test_population_vector_decodes_a_symmetric_bump():
    angles = EBParams().angles
    counts = np.exp(4 * (np.cos(angles - 1.0) - 1))
    bearing, strength = population_vector(counts, angles)
    assert bearing == pytest.approx(1.0, abs=1e-9)
    assert 0 < strength < 1
    assert math.isnan(population_vector(np.zeros(32), angles)[0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "north", None])
def test_non_finite_cue_bearing_raises(eb, bad):
    with pytest.raises(ValueError, match="finite number of radians"):
        eb.cue(bad, 100.0)


def test_bad_params_raise():
    with pytest.raises(ValueError, match="n_columns"):
        EBParams(n_columns=4)
    with pytest.raises(ValueError, match="gating_alpha"):
        EBParams(gating_alpha=1.5)
    with pytest.raises(ValueError, match="duration_ms"):
        EllipsoidBody(seed=0).hold(-1.0)
