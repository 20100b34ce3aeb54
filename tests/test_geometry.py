import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cx_bodysize import parallax_angles, parallax_ratio


def test_eq1_matches_law_of_sines_on_a_known_triangle():
    # Viewpoints 1 m apart on the x axis, target 3 m from the second one at 60 deg.
    p1, p2 = (0.0, 0.0), (1.0, 0.0)
    target = (1.0 + 3.0 * math.cos(math.radians(60)), 3.0 * math.sin(math.radians(60)))
    a, b, E = parallax_angles(p1, p2, target)
    assert E == pytest.approx(1.0)
    assert b == pytest.approx(math.radians(60))
    assert parallax_ratio(a, b) == pytest.approx(3.0)


@given(
    x=st.floats(-5, 5),
    y=st.floats(0.05, 5),
    dx=st.floats(-1, 1),
    dy=st.floats(-1, 1),
)
def test_round_trip_distance(x, y, dx, dy):
    p1 = np.array([0.0, 0.0])
    p2 = np.array([dx, dy])
    target = np.array([x, y])
    E = np.hypot(dx, dy)
    if E < 1e-3:
        return
    # Skip near-collinear layouts: no parallax to measure.
    cross = abs(dx * (y - 0.0) - dy * (x - 0.0)) / E
    if cross < 1e-2 or np.linalg.norm(target - p2) < 1e-2:
        return
    a, b, E = parallax_angles(p1, p2, target)
    assert E * parallax_ratio(a, b) == pytest.approx(np.linalg.norm(target - p2), rel=1e-6)


def test_3d_points_work():
    a, b, E = parallax_angles((0, 0, 0.45), (0, 0, 0.35), (0.5, 0.2, 0.0))
    d = math.dist((0, 0, 0.35), (0.5, 0.2, 0.0))
    assert E * parallax_ratio(a, b) == pytest.approx(d)


@pytest.mark.parametrize(
    "alpha, beta, match",
    [
        (float("nan"), 1.0, "alpha"),
        (0.5, float("inf"), "beta"),
        (0.0, 1.0, "alpha"),
        (0.5, math.pi, "beta"),
        (-0.1, 1.0, "alpha"),
        (1.0, 1.0, "beta must exceed alpha"),
        (1.0, 0.5, "beta must exceed alpha"),
        ("x", 1.0, "alpha"),
    ],
)
def test_bad_angles_raise_with_name_and_value(alpha, beta, match):
    with pytest.raises(ValueError, match=match):
        parallax_ratio(alpha, beta)


def test_parallax_angles_rejects_degenerate_layouts():
    with pytest.raises(ValueError, match="baseline is zero"):
        parallax_angles((0, 0), (0, 0), (1, 1))
    with pytest.raises(ValueError, match="no parallax"):
        parallax_angles((0, 0), (1, 0), (3, 0))
    with pytest.raises(ValueError, match="p2"):
        parallax_angles((0, 0), (1, float("nan")), (3, 1))
    with pytest.raises(ValueError, match="one dimension"):
        parallax_angles((0, 0), (1, 0, 0), (3, 1))
