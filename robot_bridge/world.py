"""The world around the robot: the ground and a red ball, in SI units with y up.

The ground is a thick static box whose top face is the line y = 0, so nothing can tunnel
through it. The ball is a dynamic disc (a sphere seen from the side) with the moment of
inertia of a solid sphere. pymunk has no rolling resistance, so `World.damp_ball` applies
one while the ball is on the ground; without it a touched ball would roll for ever.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from cx_bodysize.validation import Validated, param

__all__ = ["BallParams", "World"]

#: Collision categories (bit masks) of the ground and the ball.
GROUND_CATEGORY = 0b0010
BALL_CATEGORY = 0b0100


@dataclass(frozen=True)
class BallParams(Validated):
    """The red ball and the ground it rests on.

    Parameters
    ----------
    radius_m : float, m, > 0
        Ball radius (3.5 cm).
    mass_kg : float, kg, > 0
        Ball mass (50 g).
    friction : float, >= 0
        Ball friction coefficient (pymunk multiplies it with the other shape's).
    elasticity : float, in [0, 1]
        Coefficient of restitution of the ball.
    rolling_decay_per_s : float, 1/s, >= 0
        Exponential decay rate of the ball's speed while it touches the ground.
    ground_friction : float, >= 0
        Friction coefficient of the ground.
    """

    radius_m: float = param(0.035, gt=0)  # m
    mass_kg: float = param(0.05, gt=0)  # kg
    friction: float = param(0.5, ge=0)
    elasticity: float = param(0.2, ge=0, le=1)
    rolling_decay_per_s: float = param(1.5, ge=0)  # 1/s
    ground_friction: float = param(1.0, ge=0)


class World:
    """Ground and one ball in a pymunk space.

    The space should use a collision slop suited to metres (`CatchScene` sets 0.5 mm).

    Parameters
    ----------
    space : pymunk.Space
    params : BallParams, optional
    ball_x_m : float, m
        Initial horizontal position of the ball's centre; it rests on the ground.
    """

    def __init__(
        self, space: pymunk.Space, params: BallParams | None = None, ball_x_m: float = 0.5
    ):
        self.space = space
        self.params = params if params is not None else BallParams()
        p = self.params
        ground = pymunk.Poly(
            space.static_body, [(-1e3, -1.0), (1e3, -1.0), (1e3, 0.0), (-1e3, 0.0)]
        )
        ground.friction = p.ground_friction
        ground.elasticity = 0.0
        ground.filter = pymunk.ShapeFilter(categories=GROUND_CATEGORY)
        self.ground = ground
        moment = 0.4 * p.mass_kg * p.radius_m**2  # solid sphere
        self.ball = pymunk.Body(p.mass_kg, moment)
        self.ball_shape = pymunk.Circle(self.ball, p.radius_m)
        self.ball_shape.friction = p.friction
        self.ball_shape.elasticity = p.elasticity
        self.ball_shape.filter = pymunk.ShapeFilter(categories=BALL_CATEGORY)
        space.add(ground, self.ball, self.ball_shape)
        self.place_ball(ball_x_m)

    @property
    def radius_m(self) -> float:
        """Ball radius, m."""
        return self.params.radius_m

    def place_ball(self, x_m: float) -> None:
        """Put the ball at rest on the ground with its centre at ``x_m`` (m)."""
        if not math.isfinite(x_m):
            raise ValueError(f"x_m must be finite, got x_m={x_m!r}")
        self.ball.position = (float(x_m), self.params.radius_m)
        self.ball.angle = 0.0
        self.ball.velocity = (0.0, 0.0)
        self.ball.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(self.ball)

    def ball_position(self) -> np.ndarray:
        """Ball centre, shape (2,), m."""
        return np.array(self.ball.position, dtype=float)

    def rolling(self, dt_s: float) -> tuple[pymunk.Body, float, float]:
        """What `damp_ball` does over a step of ``dt_s`` (s), for the compiled stepper
        (`robot_bridge.stepper`): the ball, the height (m) below which it rests on the
        ground, and the factor on its velocity and spin."""
        return (
            self.ball,
            self.params.radius_m + 2e-3,
            math.exp(-self.params.rolling_decay_per_s * dt_s),
        )

    def damp_ball(self, dt_s: float) -> None:
        """Rolling resistance: decay the ball's speed while it rests on the ground."""
        ball = self.ball
        if ball.position.y < self.params.radius_m + 2e-3:
            v, w = ball.velocity, ball.angular_velocity
            if v.x == 0.0 and w == 0.0:  # at rest: nothing to decay
                return
            f = math.exp(-self.params.rolling_decay_per_s * dt_s)
            ball.velocity = (v.x * f, v.y)
            ball.angular_velocity = w * f
