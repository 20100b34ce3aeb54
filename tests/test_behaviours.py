"""Tests of robot_bridge.behaviours: approach, stand, crouch, look, reach."""

import numpy as np
import pytest

from robot_bridge import behaviours
from robot_bridge.behaviours import BehaviourParams
from robot_bridge.scene import CatchScene


def test_approach_steps_forward_about_2_5_cm_with_seeded_noise():
    a = CatchScene(0.0, 1.5, seed=3)
    b = CatchScene(0.0, 1.5, seed=3)
    c = CatchScene(0.0, 1.5, seed=4)
    d0 = a.ball_distance_m
    walked = a.approach(20)
    assert walked == b.approach(20)
    assert walked != c.approach(20)
    assert walked == pytest.approx(20 * 0.025, rel=0.1)
    assert a.ball_distance_m == pytest.approx(d0 - walked, abs=2e-3)
    assert a.is_upright()


def test_noise_free_steps_are_exact():
    s = CatchScene(0.0, 1.0, seed=0, step_noise=0.0)
    assert s.approach(4) == pytest.approx(0.1)


def test_approach_does_not_touch_a_ball_out_of_the_way():
    s = CatchScene(0.0, 0.2, seed=0)
    ball0 = s.world.ball_position()
    s.approach(5)  # ~12.5 cm: the toes stop short of the ball
    assert np.allclose(s.world.ball_position(), ball0, atol=1e-6)


def test_approach_pushes_a_ball_in_the_way():
    s = CatchScene(0.0, 0.06, seed=0, step_noise=0.0)
    x0 = s.world.ball_position()[0]
    s.approach(3)
    assert s.world.ball_position()[0] > x0 + 0.02
    assert s.ball_distance_m > 0.0  # pushed ahead, not through the foot
    assert s.world.ball_position()[1] > s.world.radius_m - 2e-3


def test_crouch_and_stand_move_the_camera_down_and_back_up():
    s = CatchScene(0.0, 0.5, seed=0)
    y_stand = s.robot.camera_position()[1]
    s.crouch()
    y_crouch = s.robot.camera_position()[1]
    s.stand()
    assert y_crouch < y_stand - 0.05
    assert s.robot.camera_position()[1] == pytest.approx(y_stand, abs=0.01)


def test_look_centres_the_ball():
    s = CatchScene(0.0, 0.25, seed=0)
    det = behaviours.look(s)
    assert det.visible and abs(det.centroid_px - 120.0) < 2.0


def test_reach_leaves_a_far_ball_alone_and_returns_to_the_crouch():
    s = CatchScene(0.12, 0.6, seed=0)
    s.crouch()
    before = (s.world.ball_position(), s.robot.camera_position())
    s.reach()
    assert np.allclose(s.world.ball_position(), before[0], atol=1e-6)
    assert np.allclose(s.robot.camera_position(), before[1], atol=2e-3)
    assert s.is_upright()


def test_reach_moves_a_near_ball():
    s = CatchScene(0.0, 0.15, seed=0)
    x0 = s.world.ball_position()[0]
    s.reach()
    assert abs(s.world.ball_position()[0] - x0) > 0.005


@pytest.mark.parametrize("tool", [0.0, 0.12])
def test_reach_sweeps_from_the_toes_and_pushes_balls_away(tool):
    # No blind zone in front of the toes, and a touched ball is pushed away from the robot,
    # never dragged back against the feet.
    for d in (0.035, 0.06, 0.1, 0.15):
        s = CatchScene(tool, d, seed=0)
        s.crouch()
        x0 = s.world.ball_position()[0]
        s.reach()
        assert s.world.ball_position()[0] > x0 + 0.02, d
        assert s.is_upright()


@pytest.mark.parametrize(
    "field, value", [("step_length_m", -0.02), ("look_iterations", 0), ("tip_hover_m", 0.01)]
)
def test_bad_behaviour_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        BehaviourParams(**{field: value})


def test_negative_steps_are_rejected():
    with pytest.raises(ValueError, match="steps"):
        CatchScene(0.0, 0.5, seed=0).approach(-1)
