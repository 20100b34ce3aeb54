"""Tests of robot_bridge.scene.CatchScene: parallax geometry, reach, catching, stability."""

import math

import numpy as np
import pytest

from cx_bodysize.geometry import parallax_ratio
from robot_bridge import behaviours
from robot_bridge.scene import CatchScene, RobotFellError


@pytest.mark.parametrize("distance", [0.2, 0.35, 0.5, 0.8, 1.1, 1.5])
def test_parallax_through_the_camera_gives_the_distance(distance):
    s = CatchScene(0.0, distance, seed=0)
    alpha, beta, E = s.acquire_parallax()
    D = s.camera_to_ball_m()
    assert parallax_ratio(alpha, beta) * E == pytest.approx(D, rel=0.03)
    assert D == pytest.approx(s.last_acquisition.true_distance_m)
    assert 0.05 <= E <= 0.15


def test_acquisition_with_noise_is_reproducible_and_close():
    a = CatchScene(0.0, 0.4, seed=5, centroid_noise_px=0.5).acquire_parallax()
    b = CatchScene(0.0, 0.4, seed=5, centroid_noise_px=0.5).acquire_parallax()
    assert a == b
    s = CatchScene(0.0, 0.4, seed=5, centroid_noise_px=0.5)
    alpha, beta, E = s.acquire_parallax()
    assert parallax_ratio(alpha, beta) * E == pytest.approx(s.camera_to_ball_m(), rel=0.1)


@pytest.fixture(scope="module")
def reaches():
    return {t: CatchScene(t, 0.2, seed=0).true_reach_m() for t in (0.0, 0.06, 0.12, 0.2)}


def test_reach_without_and_with_the_tool(reaches):
    assert reaches[0.0] == pytest.approx(0.22, abs=0.03)
    assert reaches[0.12] == pytest.approx(0.34, abs=0.03)
    assert reaches[0.12] - reaches[0.0] == pytest.approx(0.12, abs=0.02)


def test_reach_grows_with_tool_length(reaches):
    values = [reaches[t] for t in sorted(reaches)]
    assert all(np.isfinite(values))
    assert np.all(np.diff(values) > 0.03)


@pytest.mark.parametrize("tool", [0.0, 0.12])
def test_catch_inside_and_outside_the_reach(tool, reaches):
    r = reaches[tool]
    inside = CatchScene(tool, r - 0.03, seed=1)
    inside.acquire_parallax()
    assert inside.attempt_catch() is True
    outside = CatchScene(tool, r + 0.03, seed=1)
    outside.acquire_parallax()
    assert outside.attempt_catch() is False
    assert inside.is_upright() and outside.is_upright()


@pytest.mark.parametrize("tool", [0.0, 0.12])
def test_reach_boundary_lies_inside_the_networks_range(tool, reaches):
    s = CatchScene(tool, reaches[tool], seed=0)
    alpha, beta, E = s.acquire_parallax()
    k = parallax_ratio(alpha, beta)
    assert 1.3 < k < 4.5


def test_too_far_ball_has_small_image_and_parallax_out_of_range():
    near = CatchScene(0.0, 0.25, seed=0)
    far = CatchScene(0.0, 1.5, seed=0)
    near.acquire_parallax()
    alpha, beta, _ = far.acquire_parallax()
    assert far.ball_size_px < 0.5 * near.ball_size_px
    assert parallax_ratio(alpha, beta) > 5.45


def test_place_ball_and_reset():
    s = CatchScene(0.0, 0.5, seed=2)
    first = s.acquire_parallax()
    s.approach(2)
    s.place_ball(0.8)
    assert s.ball_distance_m == pytest.approx(0.8, abs=1e-3)
    s.reset()
    assert s.ball_distance_m == pytest.approx(0.5, abs=1e-3)
    assert s.acquire_parallax() == first


def test_ball_out_of_view_reads_not_visible():
    s = CatchScene(0.0, 0.5, seed=0)
    s.world.place_ball(s.robot.toe_x() - 3.0)  # behind the robot
    assert not s.ball_visible
    alpha, beta, E = s.acquire_parallax()
    assert math.isnan(alpha) and math.isnan(beta) and E > 0
    assert s.attempt_catch() is False


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"ball_distance_m": 0.01}, "ball_distance_m"),
        ({"ball_distance_m": -0.3}, "ball_distance_m"),
        ({"tool_length_m": -0.12}, "tool_length_m"),
        ({"step_noise": -0.1}, "step_noise"),
        ({"dt_s": 0.0}, "dt_s"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CatchScene(**kwargs)


def test_fall_raises_robot_fell_error_until_reset():
    s = CatchScene(0.12, 0.5, seed=0)
    assert s.is_upright()
    s.robot.bodies["foot"].angle = -0.5  # knock the robot over (foot tipped onto its toes)
    assert not s.is_upright()
    for program in (s.acquire_parallax, s.attempt_catch, lambda: s.approach(1), s.crouch):
        with pytest.raises(RobotFellError, match="not upright"):
            program()
    s.reset()
    assert s.is_upright()
    s.acquire_parallax()


def _check_cycle(s, i):
    x, y = s.world.ball_position()
    assert s.is_upright(), i
    assert np.isfinite([x, y]).all(), i
    assert y > s.world.radius_m - 3e-3, i  # not into the ground
    assert x > s.robot.toe_x(), i  # not through the robot
    assert s.world.ball.velocity.length < 20.0, i  # no explosion


@pytest.mark.slow
@pytest.mark.parametrize("tool, seed", [(0.0, 11), (0.12, 12)])
def test_1000_approach_crouch_reach_cycles_are_stable(tool, seed):
    # Random balls, reachable and not, noisy steps and camera; the robot must stay upright
    # after every cycle, and the reach must touch every ball inside it and none beyond.
    s = CatchScene(tool, 0.5, seed=seed, centroid_noise_px=0.5, step_noise=0.10)
    reach = s.true_reach_m()
    rng = np.random.default_rng(seed)
    touched = {"inside": [], "beyond": []}
    caught = 0
    for i in range(1000):
        if s.ball_distance_m > reach + 0.1:
            s.place_ball(float(rng.uniform(s.world.radius_m + 0.005, reach + 0.1)))
        s.approach(1)
        s.crouch()
        behaviours.look(s)
        d = s.ball_distance_m
        x0 = s.world.ball_position()[0]
        caught += s.attempt_catch()
        moved = s.world.ball_position()[0] - x0
        assert moved > -2e-3, i  # pushed away, never pulled back towards the feet
        if d < reach - 0.02:
            touched["inside"].append(moved > 1e-3)
        elif d > reach + 0.02:
            touched["beyond"].append(moved > 1e-3)
        _check_cycle(s, i)
    assert all(touched["inside"]) and len(touched["inside"]) > 100
    assert not any(touched["beyond"]) and len(touched["beyond"]) > 50
    assert 100 < caught < 1000


@pytest.mark.slow
@pytest.mark.parametrize("tool", [0.0, 0.12])
def test_closed_loop_usage_never_falls(tool):
    # The lead's closed loop: place a ball 0.4-1.5 m away, then up to 30 times acquire the
    # parallax and either reach or walk 5 steps, until a catch. 5 seeds per tool.
    for seed in range(5):
        s = CatchScene(tool, 0.5, seed=seed, centroid_noise_px=0.5, step_noise=0.10)
        rng = np.random.default_rng(100 + seed)
        for episode in range(4):
            s.place_ball(float(rng.uniform(0.4, 1.5)))
            for i in range(30):
                s.acquire_parallax()
                if rng.random() < 0.5:
                    if s.attempt_catch():
                        break
                else:
                    s.approach(5)
                _check_cycle(s, (seed, episode, i))
