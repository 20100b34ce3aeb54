"""Tests of robot_bridge.world: the ground and the ball."""

import numpy as np
import pymunk
import pytest

from robot_bridge.world import BallParams, World


def _space():
    s = pymunk.Space()
    s.gravity = (0.0, -9.81)
    s.collision_slop = 5e-4  # metres, as CatchScene sets it
    return s


def _run(space, world, seconds, dt=1 / 500):
    for _ in range(int(seconds / dt)):
        space.step(dt)
        world.damp_ball(dt)


def test_ball_rests_on_the_ground():
    space = _space()
    w = World(space, ball_x_m=0.4)
    _run(space, w, 2.0)
    x, y = w.ball_position()
    assert x == pytest.approx(0.4, abs=1e-4)
    assert y == pytest.approx(w.radius_m, abs=1e-3)


def test_pushed_ball_rolls_and_comes_to_rest():
    space = _space()
    w = World(space, ball_x_m=0.0)
    w.ball.velocity = (1.0, 0.0)
    _run(space, w, 0.5)
    mid = w.ball_position()[0]
    _run(space, w, 6.0)
    end = w.ball_position()[0]
    assert 0.05 < mid < end < 2.0
    assert abs(w.ball.velocity.x) < 0.01
    assert w.ball_position()[1] > w.radius_m - 2e-3  # no tunnelling into the ground


def test_dropped_ball_does_not_tunnel():
    space = _space()
    w = World(space, ball_x_m=0.0)
    w.ball.position = (0.0, 1.0)
    w.ball.velocity = (0.0, -8.0)
    _run(space, w, 1.0)
    assert w.ball_position()[1] > w.radius_m - 3e-3


def test_place_ball_puts_it_at_rest():
    space = _space()
    w = World(space)
    w.ball.velocity = (3.0, 1.0)
    w.place_ball(0.7)
    assert np.allclose(w.ball_position(), [0.7, w.radius_m])
    assert w.ball.velocity.length == 0.0


def test_default_ball_is_the_papers_ball():
    p = BallParams()
    assert 0.03 <= p.radius_m <= 0.04 and 0.04 <= p.mass_kg <= 0.06


@pytest.mark.parametrize(
    "field, value", [("radius_m", -0.035), ("mass_kg", 0.0), ("elasticity", 1.5)]
)
def test_bad_ball_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        BallParams(**{field: value})
