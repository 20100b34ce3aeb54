"""The top-view arena: the robot's pose, balls on the floor, and the camera's azimuths.

A square floor of ``size_m`` (2 m), seen from above, x and y in metres, headings in
radians counter-clockwise from +x. The robot is a point (between its toes) with a heading;
it turns in place in steps of about 10 degrees and walks forward about 2.5 cm a step, both
with noise. Its camera sees a ball when the ball lies within the 58-degree horizontal
field of view (Darwin-OP, 320 px wide) and gives the ball's azimuth relative to the
heading. The catch itself is the sagittal ``CatchScene``, at the robot's distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["ArenaParams", "Ball", "Sighting", "TopViewArena", "wrap"]


def wrap(angle: float) -> float:
    """Wrap an angle (rad) into (-pi, pi]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@dataclass(frozen=True)
class ArenaParams:
    """The arena and the robot's moves in it.

    Attributes
    ----------
    size_m : float, m
        Side of the square floor.
    margin_m : float, m
        Balls are placed at least this far from the walls.
    turn_step_deg : float, deg
        One turn step in place.
    turn_noise : float
        Relative standard deviation of a turn step.
    step_length_m : float, m
        One walking step (as ``BehaviourParams.step_length_m``).
    step_noise : float
        Relative standard deviation of a step's length.
    heading_noise_deg : float, deg
        Standard deviation of the heading's drift per walking step.
    fov_deg : float, deg
        Horizontal field of view of the camera (Darwin-OP: 58).
    width_px : int, px
        Image width (Darwin-OP: 320 px).
    azimuth_noise_px : float, px
        Gaussian noise on a ball's image column.
    ball_radius_m : float, m
    """

    size_m: float = 2.0
    margin_m: float = 0.15
    turn_step_deg: float = 10.0
    turn_noise: float = 0.10
    step_length_m: float = 0.025
    step_noise: float = 0.10
    heading_noise_deg: float = 1.0
    fov_deg: float = 58.0
    width_px: int = 320
    azimuth_noise_px: float = 0.5
    ball_radius_m: float = 0.035

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v < 0
            ):
                raise ValueError(f"ArenaParams.{f.name} must be a finite number >= 0, got {v!r}")
        for name in (
            "size_m",
            "turn_step_deg",
            "step_length_m",
            "fov_deg",
            "width_px",
            "ball_radius_m",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"ArenaParams.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.fov_deg < 180:
            raise ValueError(f"ArenaParams.fov_deg must be in (0, 180), got {self.fov_deg!r}")
        if 2 * self.margin_m >= self.size_m:
            raise ValueError("ArenaParams.margin_m must be less than half of size_m")

    @property
    def focal_px(self) -> float:
        """Horizontal focal length, px."""
        return self.width_px / 2 / math.tan(math.radians(self.fov_deg) / 2)


@dataclass
class Ball:
    """A ball on the floor, and its number in order of appearance.

    Attributes
    ----------
    x, y : float, m
        Position on the floor.
    colour : str
        "red" (a target) or "blue" (a distractor).
    number : int
        Order of appearance.
    """

    x: float
    y: float
    colour: str = "red"
    number: int = 0


@dataclass(frozen=True)
class Sighting:
    """A ball seen by the camera.

    Attributes
    ----------
    ball : Ball
    azimuth : float, rad
        Bearing of the ball from the optical axis, left positive (measured, with noise).
    column_px : float, px
        Image column of the ball's centre.
    width_px : float, px
        Apparent width.
    """

    ball: Ball
    azimuth: float
    column_px: float
    width_px: float


class TopViewArena:
    """A robot and balls on a square floor.

    Parameters
    ----------
    params : ArenaParams, optional
    pose : tuple of float
        Initial (x m, y m, heading rad).
    seed : int, numpy.random.SeedSequence or Generator, optional
        Draws the turn, step and camera noise.

    Raises
    ------
    ValueError
        If the pose is not finite or lies outside the floor.
    """

    def __init__(
        self, params: ArenaParams | None = None, pose=(1.0, 1.0, 0.0), *, seed=None
    ) -> None:
        self.params = ArenaParams() if params is None else params
        if not isinstance(self.params, ArenaParams):
            raise ValueError(f"params must be ArenaParams, got {params!r}")
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.balls: list[Ball] = []
        self.set_pose(*pose)

    # --- geometry ----------------------------------------------------------------------
    def inside(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """Whether (x, y) (m) lies on the floor, at least ``margin_m`` (m) from the walls."""
        s = self.params.size_m
        return margin_m <= x <= s - margin_m and margin_m <= y <= s - margin_m

    def set_pose(self, x: float, y: float, heading: float) -> None:
        """Put the robot at (x m, y m) facing ``heading`` (rad)."""
        for name, v in (("x", x), ("y", y), ("heading", heading)):
            if not isinstance(v, int | float | np.floating) or not math.isfinite(v):
                raise ValueError(f"pose {name} must be a finite number, got {name}={v!r}")
        if not self.inside(x, y):
            raise ValueError(f"pose ({x!r}, {y!r}) lies outside the {self.params.size_m} m arena")
        self.x, self.y, self.heading = float(x), float(y), wrap(float(heading))

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x m, y m, heading rad)."""
        return self.x, self.y, self.heading

    def add_ball(self, x: float, y: float, colour: str = "red", number: int | None = None) -> Ball:
        """Place a ball at (x, y), m.

        Raises
        ------
        ValueError
            If the position is not finite or lies outside the arena (the ball must lie
            wholly on the floor).
        """
        for name, v in (("x", x), ("y", y)):
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float | np.floating)
                or not math.isfinite(v)
            ):
                raise ValueError(f"ball {name} must be a finite number of metres, got {name}={v!r}")
        if not self.inside(x, y, self.params.ball_radius_m):
            raise ValueError(
                f"ball at ({x!r}, {y!r}) m lies outside the {self.params.size_m} m x "
                f"{self.params.size_m} m arena"
            )
        if colour not in ("red", "blue"):
            raise ValueError(f"colour must be 'red' or 'blue', got {colour!r}")
        ball = Ball(float(x), float(y), colour, len(self.balls) if number is None else int(number))
        self.balls.append(ball)
        return ball

    def remove_ball(self, ball: Ball) -> None:
        """Take a ball off the floor (it was caught)."""
        self.balls.remove(ball)

    def distance_m(self, ball: Ball) -> float:
        """Distance from the robot (its toes) to the ball's centre, m (ground truth)."""
        return math.hypot(ball.x - self.x, ball.y - self.y)

    def bearing(self, ball: Ball) -> float:
        """True bearing of the ball from the heading, rad, left positive (ground truth)."""
        return wrap(math.atan2(ball.y - self.y, ball.x - self.x) - self.heading)

    # --- moving --------------------------------------------------------------------------
    def turn(self, steps: int) -> float:
        """Turn in place ``steps`` steps (> 0 left); return the angle turned, rad."""
        if isinstance(steps, bool) or int(steps) != steps:
            raise ValueError(f"steps must be an integer, got steps={steps!r}")
        p = self.params
        total = 0.0
        for _ in range(abs(int(steps))):
            total += math.copysign(
                math.radians(p.turn_step_deg) * (1 + p.turn_noise * self.rng.standard_normal()),
                steps,
            )
        self.heading = wrap(self.heading + total)
        return total

    def walk(self, steps: int) -> float:
        """Walk ``steps`` steps forward (stopping at the walls); return the distance, m."""
        if isinstance(steps, bool) or int(steps) != steps or steps < 0:
            raise ValueError(f"steps must be a non-negative integer, got steps={steps!r}")
        p = self.params
        walked = 0.0
        for _ in range(int(steps)):
            length = max(0.0, p.step_length_m * (1 + p.step_noise * self.rng.standard_normal()))
            walked += self.advance(length)
        return walked

    def advance(self, distance_m: float) -> float:
        """Move ``distance_m`` (m) along the heading (with heading drift); return the distance moved (m)."""
        p = self.params
        nx = self.x + distance_m * math.cos(self.heading)
        ny = self.y + distance_m * math.sin(self.heading)
        s = p.size_m
        nx, ny = min(max(nx, 0.0), s), min(max(ny, 0.0), s)
        moved = math.hypot(nx - self.x, ny - self.y)
        self.x, self.y = nx, ny
        n_steps = max(1, round(distance_m / p.step_length_m))
        drift = math.radians(p.heading_noise_deg) * math.sqrt(n_steps) * self.rng.standard_normal()
        self.heading = wrap(self.heading + drift)
        return moved

    # --- seeing ----------------------------------------------------------------------------
    def look(self) -> list[Sighting]:
        """The balls in the camera's horizontal field, with measured azimuths."""
        p = self.params
        f = p.focal_px
        out = []
        for ball in self.balls:
            az = self.bearing(ball)
            if abs(az) > math.radians(p.fov_deg) / 2:
                continue
            column = (
                p.width_px / 2 - f * math.tan(az) + p.azimuth_noise_px * self.rng.standard_normal()
            )
            if not 0 <= column <= p.width_px:
                continue
            d = max(self.distance_m(ball), p.ball_radius_m)
            width = 2 * f * p.ball_radius_m / d
            out.append(Sighting(ball, math.atan((p.width_px / 2 - column) / f), column, width))
        return out

    def random_position(
        self, rng: np.random.Generator, min_distance_m: float = 0.4
    ) -> tuple[float, float]:
        """A random ball position (m) inside the margins, at least ``min_distance_m`` (m) from the robot."""
        p = self.params
        for _ in range(1000):
            x, y = rng.uniform(p.margin_m, p.size_m - p.margin_m, 2)
            if math.hypot(x - self.x, y - self.y) >= min_distance_m:
                return float(x), float(y)
        raise RuntimeError("no ball position found far enough from the robot")
