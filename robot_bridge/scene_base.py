"""What every catch scene shares, whatever its body's kind (`robot_bridge.CatchScene` for a
humanoid, `robot_bridge.mobile.DriveByScene` for a mobile manipulator): the construction
from a robot experiment's config, the averaging of a view's camera frames, and the record
of a parallax acquisition."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cx_bodysize.validation import check_int, check_number
from robot_bridge.camera import Detection, PinholeCamera
from robot_bridge.world import BallParams

__all__ = ["ParallaxAcquisition", "SceneBase"]


@dataclasses.dataclass(frozen=True)
class ParallaxAcquisition:
    """The record of one `CatchScene.acquire_parallax` (positions for evaluation and drawing).

    Attributes
    ----------
    alpha, beta : float, rad
        Angles from the displacement direction at t1 (standing) and t2 (crouched).
    E_m : float, m
        Camera displacement, measured from the simulated camera positions.
    p1, p2 : tuple of float, m
        Camera positions standing and crouched.
    elevation1, elevation2 : float, rad
        The camera's elevation angles of the ball.
    ball : tuple of float, m
        Ball centre at t2 (ground truth, for evaluation).
    """

    alpha: float
    beta: float
    E_m: float
    p1: tuple[float, float]
    p2: tuple[float, float]
    elevation1: float
    elevation2: float
    ball: tuple[float, float]

    @property
    def true_distance_m(self) -> float:
        """Distance from the crouched camera to the ball centre, m (ground truth)."""
        return math.dist(self.p2, self.ball)


class SceneBase:
    """The mixin of a catch scene: the settings every one checks and keeps
    (``_configure``), ``from_config`` and the frame averaging of its views (a subclass
    has ``detect()``)."""

    frames_per_look: int
    #: Why a ball may not be nearer than its radius, for the error that says so.
    _ball_too_near = ""

    def _configure(
        self,
        body,
        tool_length_m,
        ball_distance_m,
        seed,
        *,
        centroid_noise_px,
        step_noise,
        motion_threshold_px,
        frames_per_look,
        dt_s,
        params,
        camera_params,
        ball_params,
        behaviour,
    ) -> None:
        """Check and keep a scene's settings (each error names the scene's class): the
        ``body`` (a :class:`~robot_bridge.bodies.Body`) and its ``params``,
        ``camera_params`` and ``behaviour`` unless given, the tool on the arm, the noise,
        the physics step ``dt_s`` (s, at most 10 ms: the servos are stable) and the first
        ball's distance; then the camera."""
        name = type(self).__name__
        self.body = body
        base = params if params is not None else body.params
        tool_length_m = check_number(name, "tool_length_m", tool_length_m, ge=0, le=0.5)
        self.params = dataclasses.replace(base, tool_length_m=float(tool_length_m))
        self.camera_params = camera_params if camera_params is not None else body.camera
        self.ball_params = ball_params if ball_params is not None else BallParams()
        self.behaviour = behaviour if behaviour is not None else body.behaviour
        self.step_noise = float(check_number(name, "step_noise", step_noise, ge=0))
        self.centroid_noise_px = float(
            check_number(name, "centroid_noise_px", centroid_noise_px, ge=0)
        )
        self.motion_threshold_px = float(
            check_number(name, "motion_threshold_px", motion_threshold_px, gt=0)
        )
        self.dt_s = float(check_number(name, "dt_s", dt_s, gt=0, le=0.01))
        self.frames_per_look = check_int(name, "frames_per_look", frames_per_look, ge=1)
        self.seed = seed
        self.initial_ball_distance_m = float(self._check_ball_distance(ball_distance_m))
        self.camera = PinholeCamera(self.camera_params, self.centroid_noise_px)
        self.last_acquisition: ParallaxAcquisition | None = None

    def _check_ball_distance(self, d: float) -> float:
        """``d`` (m) if the ball is not nearer than its radius."""
        r = self.ball_params.radius_m
        d = check_number(type(self).__name__, "ball_distance_m", d)
        if d < r:
            raise ValueError(
                f"{type(self).__name__}.ball_distance_m must be at least the ball radius "
                f"({r} m){self._ball_too_near}, got {d!r}"
            )
        return d

    @classmethod
    def from_config(
        cls,
        config,
        ball_distance_m: float,
        seed: int | np.random.SeedSequence | None = None,
        *,
        tool_length_m: float | None = None,
    ):
        """The scene of a robot experiment's config: the one place a scene is built from one.

        ``config`` gives ``tool_length_m`` (unless ``tool_length_m`` is given),
        ``centroid_noise_px``, ``step_noise``, ``frames_per_look`` and ``body`` (its
        ``robot_body`` if it has one: the camera quantised as the config says) (a
        :class:`~robot_bridge.experiments.catch.CatchConfig` or any config with them).
        A :class:`numpy.random.SeedSequence` is copied first (the scene spawns from it), so
        that two scenes of one seed sequence have the same noise.
        """
        if isinstance(seed, np.random.SeedSequence):
            seed = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key)
        return cls(
            config.tool_length_m if tool_length_m is None else tool_length_m,
            float(ball_distance_m),
            seed=seed,
            centroid_noise_px=config.centroid_noise_px,
            step_noise=config.step_noise,
            frames_per_look=config.frames_per_look,
            body=getattr(config, "robot_body", None) or getattr(config, "body", None),
        )

    def _averaged(self, first: Detection) -> Detection:
        """``first`` and ``frames_per_look - 1`` more frames, their elevations averaged."""
        if not first.visible or self.frames_per_look == 1:
            return first
        frames = [first] + [self.detect() for _ in range(self.frames_per_look - 1)]
        if not all(f.visible for f in frames):
            return first
        return first._replace(
            centroid_px=float(np.mean([f.centroid_px for f in frames])),
            elevation_rad=float(np.mean([f.elevation_rad for f in frames])),
        )
