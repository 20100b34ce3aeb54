"""`CatchScene`: the robot, the ground, one red ball and the camera, for catch trials.

One scene owns one pymunk space with a fixed physics step, one `DarwinOP`, one `World`
and one `PinholeCamera`. What the brain may use comes through the camera and the robot's
proprioception (`acquire_parallax`, `attempt_catch`, `detect`); the ground truth
(`ball_distance_m`, `true_reach_m`, `camera_to_ball_m`) is for evaluation only.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
import pymunk

from cx_bodysize.validation import check_number
from robot_bridge import behaviours
from robot_bridge.behaviours import BehaviourParams
from robot_bridge.bodies import DEFAULT_BODY, Body, load_body
from robot_bridge.camera import CameraParams, Detection
from robot_bridge.darwin import DarwinOP, RobotFellError
from robot_bridge.ground_truth import farthest_boundary
from robot_bridge.kinematics import HumanoidParams
from robot_bridge.scene_base import ParallaxAcquisition, SceneBase
from robot_bridge.stepper import Stepper
from robot_bridge.world import BallParams, World

__all__ = [
    "CatchScene",
    "ParallaxAcquisition",
    "RobotFellError",
    "bench_attempt_catch",
    "scene_class",
]

GRAVITY_M_S2 = 9.81  # m/s^2


class CatchScene(SceneBase):
    """A Darwin-OP facing a red ball, with the catch-trial procedure of the paper.

    Parameters
    ----------
    tool_length_m : float, m, in [0, 0.5]
        Length of the stick on the forearm; 0 without tool, 0.12 in the paper.
    ball_distance_m : float, m, >= ball radius
        Horizontal distance from the toes to the ball centre.
    seed : int, numpy.random.SeedSequence or None
        Seeds the step-length noise and the camera noise (independent streams).
    centroid_noise_px : float, px, >= 0
        Gaussian noise on the detected ball centre row.
    step_noise : float, >= 0
        Relative standard deviation of the step length (0.10 = 10 %).
    motion_threshold_px : float, px, > 0
        The camera judges the ball touched if its centre row moved by more than this.
    frames_per_look : int, >= 1
        Camera frames averaged for each elevation of `acquire_parallax`, taken while the
        head holds still (4 frames are 0.13 s at the camera's 30 fps; the fly integrates
        parallax over 0.5-2 s of walking). The centroid noise of the average falls as
        1/sqrt(frames_per_look).
    dt_s : float, s, > 0
        Fixed physics step.
    params : HumanoidParams, optional
        Robot parameters (the body's if omitted); ``tool_length_m`` overrides its tool.
    camera_params : CameraParams, optional
        The camera (the body's if omitted).
    ball_params : BallParams, optional
    behaviour : BehaviourParams, optional
        The motor programs' timing (the body's if omitted).
    body : Body or str, optional
        The robot (`robot_bridge.bodies.load_body`: a name or a description file);
        ``darwin_op2`` if omitted.

    Notes
    -----
    The robot faces +x, its ankle starts at x = 0, the ground is y = 0. The procedure is
    the paper's Section III and Fig. 6: stand and look (alpha), crouch and look (beta),
    then reach, and let the camera tell whether the ball moved.
    """

    _ball_too_near = " so the ball is not inside the robot's foot"

    def __init__(
        self,
        tool_length_m: float = 0.0,
        ball_distance_m: float = 0.3,
        seed: int | np.random.SeedSequence | None = None,
        *,
        centroid_noise_px: float = 0.0,
        step_noise: float = 0.10,
        motion_threshold_px: float = 3.0,
        frames_per_look: int = 4,
        dt_s: float = 1.0 / 500.0,
        params: HumanoidParams | None = None,
        camera_params: CameraParams | None = None,
        ball_params: BallParams | None = None,
        behaviour: BehaviourParams | None = None,
        body: Body | str | None = None,
    ) -> None:
        self._configure(
            load_body(DEFAULT_BODY if body is None else body),
            tool_length_m,
            ball_distance_m,
            seed,
            centroid_noise_px=centroid_noise_px,
            step_noise=step_noise,
            motion_threshold_px=motion_threshold_px,
            frames_per_look=frames_per_look,
            dt_s=dt_s,
            params=params,
            camera_params=camera_params,
            ball_params=ball_params,
            behaviour=behaviour,
        )
        self.time_s = 0.0
        self._observers: list[tuple[int, object]] = []
        self._stepper: Stepper | None = None
        self._steps_taken = 0
        self.reset()

    # --- set-up ----------------------------------------------------------------------------
    @classmethod
    def from_config(
        cls,
        config,
        ball_distance_m: float,
        seed: int | np.random.SeedSequence | None = None,
        *,
        tool_length_m: float | None = None,
    ) -> CatchScene:
        """The scene of a robot experiment's config (`SceneBase.from_config`); a body of
        another kind gets its own scene (:func:`scene_class`: a ``mobile_manipulator``'s is
        `robot_bridge.mobile.DriveByScene`)."""
        body = load_body(getattr(config, "body", None) or DEFAULT_BODY)
        if cls is CatchScene and body.kind != "sagittal_humanoid":
            return scene_class(body).from_config(
                config, ball_distance_m, seed, tool_length_m=tool_length_m
            )
        return super().from_config(config, ball_distance_m, seed, tool_length_m=tool_length_m)

    def reset(self) -> None:
        """Back to the start: standing at x = 0, the first ball, fresh random streams.

        The pymunk space is rebuilt (only here), so that no contact or constraint cache
        survives and a reset scene repeats itself exactly.
        """
        self._build_space()
        ss = (
            self.seed
            if isinstance(self.seed, np.random.SeedSequence)
            else np.random.SeedSequence(self.seed)
        )
        step_ss, cam_ss = ss.spawn(2)
        self.step_rng = np.random.default_rng(step_ss)
        self.camera.rng = np.random.default_rng(cam_ss)
        self.time_s = 0.0
        self._steps_taken = 0
        self.last_acquisition = None
        self.step(int(round(0.2 / self.dt_s)))

    def _build_space(self) -> None:
        """A new pymunk space holding a new robot, standing at x = 0, and its world."""
        self.space = pymunk.Space()
        self.space.gravity = (0.0, -GRAVITY_M_S2)
        self.space.iterations = 20
        # pymunk's default slop (0.1) assumes pixels; in metres it would allow 10 cm overlap.
        self.space.collision_slop = 5e-4
        self._build_body_and_world()

    def _build_body_and_world(self) -> None:
        """The robot and the world in ``self.space`` (a subclass may build others)."""
        self.robot = DarwinOP(self.space, self.params, None, 0.0)
        self.world = World(
            self.space, self.ball_params, self.robot.toe_x() + self.initial_ball_distance_m
        )

    def place_ball(self, distance_m: float) -> None:
        """Put a new ball at rest ``distance_m`` (m) from the toes (a caught ball is replaced)."""
        distance_m = self._check_ball_distance(distance_m)
        self.world.place_ball(self.robot.toe_x() + distance_m)

    # --- physics ---------------------------------------------------------------------------
    @property
    def posture_name(self) -> str:
        """The named posture the robot is in: ``"stand"``, ``"crouch"`` (after a reach too)."""
        return self.robot.posture_name

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` fixed steps of ``dt_s``, servos and rolling included.

        Observers (:meth:`observe`) are called after the steps they asked for.
        """
        n = int(n)
        if not self._observers and n > 0 and self._compiled_step(n, None):
            return
        if not self._observers:
            for _ in range(n):
                self.robot.update_servos()
                self.space.step(self.dt_s)
                self.world.damp_ball(self.dt_s)
            self.time_s += n * self.dt_s
            self._steps_taken += n
            return
        for _ in range(n):
            self.robot.update_servos()
            self.space.step(self.dt_s)
            self.world.damp_ball(self.dt_s)
            self.time_s += self.dt_s
            self._steps_taken += 1
            for every, fn in self._observers:
                if self._steps_taken % every == 0:
                    fn(self)

    def step_targets(self, targets) -> None:
        """One physics step per row of ``targets`` (shape (steps, servos), rad, in the order
        of ``robot.servos``): the servo targets of each step, as a motor program sets them
        step by step, then kept. The same state as setting them and calling ``step(1)``."""
        targets = np.asarray(targets, dtype=float)
        if targets.ndim != 2 or targets.shape[1] != len(self.robot.servos):
            raise ValueError(
                f"targets must have shape (steps, {len(self.robot.servos)}), got {targets.shape}"
            )
        if not self._observers and len(targets) and self._compiled_step(len(targets), targets):
            return
        servos = list(self.robot.servos.values())
        for row in targets:
            for servo, value in zip(servos, row, strict=True):
                servo.target = float(value)
            self.step(1)

    def walk_steps(self, n: int, dx_m: float) -> None:
        """``n`` physics steps, the whole robot moved by ``dx_m`` (m) along x before each
        (`DarwinOP.translate`): the quasi-static walk of `behaviours.approach`. The same
        state as translating and calling ``step(1)`` ``n`` times."""
        n, dx_m = int(n), float(dx_m)
        if n < 1:
            return
        if not self._observers and self._compiled_step(n, None, shift_dx=dx_m):
            return
        for _ in range(n):
            self.robot.translate(dx_m)
            self.step(1)

    def _compiled_step(self, n: int, targets, shift_dx: float | None = None) -> bool:
        """``n`` steps in C (`robot_bridge.stepper`), the robot moved by ``shift_dx`` (m)
        before each if given; False if this scene cannot have them."""
        stepper = self._stepper
        servos = list(self.robot.servos.values())
        if stepper is None or stepper.space is not self.space or stepper.servos != servos:
            rolling = getattr(self.world, "rolling", None)
            if rolling is None:
                return False
            ball = rolling(self.dt_s)
            stepper = self._stepper = Stepper(
                self.space, servos, *(ball if ball is not None else (None, 0.0, 1.0))
            )
        shift = None if shift_dx is None else list(self.robot.bodies.values())
        if not stepper.step(self.dt_s, n, targets, shift, shift_dx or 0.0):
            return False
        if targets is None and shift is None:
            self.time_s += n * self.dt_s  # as `step` adds it
        else:
            for _ in range(n):  # as `step(1)` n times adds it
                self.time_s += self.dt_s
        self._steps_taken += n
        return True

    def observe(self, fn, every_s: float | None = None):
        """Call ``fn(scene)`` after every physics step, or every ``every_s`` (s) of simulated
        time; returns a function that stops it (for an animation, a logger, a probe)."""
        every = (
            1
            if every_s is None
            else max(
                1, int(round(check_number("CatchScene", "every_s", every_s, gt=0) / self.dt_s))
            )
        )
        entry = (every, fn)
        self._observers.append(entry)

        def stop() -> None:
            if entry in self._observers:
                self._observers.remove(entry)

        return stop

    # --- ground truth (evaluation only) ----------------------------------------------------
    @property
    def ball_distance_m(self) -> float:
        """Horizontal distance from the toes to the ball centre, m (ground truth)."""
        return float(self.world.ball.position.x) - self.robot.toe_x()

    def camera_to_ball_m(self) -> float:
        """Distance from the camera, where it is now, to the ball centre, m (ground truth).

        After `acquire_parallax` the robot is crouched, so this is the D of Eq. 1.
        """
        return float(np.linalg.norm(self.world.ball_position() - self.robot.camera_position()))

    def true_reach_m(self) -> float:
        """The largest toe-to-ball distance (m) at which the reach touches the ball.

        Found by a sweep (2 cm grid) and bisection (0.5 mm) on fresh throw-away scenes with
        the same parameters, judging contact from the physics (the ball moved by more than
        1 mm). Cached per parameter
        set. For evaluation only: never feed it to learning.
        """
        return _true_reach(self.params, self.ball_params, self.behaviour, self.dt_s)

    # --- sensing -----------------------------------------------------------------------------
    def detect(self) -> Detection:
        """Image the scene from the camera where it is now and detect the ball."""
        return self.camera.look(
            self.robot.camera_position(),
            self.robot.head_pitch(),
            self.world.ball_position(),
            self.world.radius_m,
        )

    def image(self) -> np.ndarray:
        """The camera's current image column, shape (height_px, 3), RGB in [0, 1]."""
        return self.camera.render(
            self.robot.camera_position(),
            self.robot.head_pitch(),
            self.world.ball_position(),
            self.world.radius_m,
        )

    def look(self) -> Detection:
        """Turn the head until the ball is centred in the image; the last detection.

        See `behaviours.look`: it may be ``Detection.not_visible()``.
        """
        return behaviours.look(self)

    @property
    def ball_visible(self) -> bool:
        """Whether the camera sees the ball now."""
        return self.detect().visible

    @property
    def ball_size_px(self) -> float:
        """Apparent size of the ball in the current image, px (NaN if not visible)."""
        return self.detect().size_px

    # --- the procedure -----------------------------------------------------------------------
    def acquire_parallax(self) -> tuple[float, float, float]:
        """Stand and look, crouch and look: the inputs of Eq. 1 measured by the camera.

        Returns
        -------
        alpha : float, rad
            Angle to the ball standing (t1), from the camera's displacement direction.
        beta : float, rad
            Angle to the ball crouched (t2), from the same direction.
        E_m : float, m
            Camera displacement between the two views.

        Notes
        -----
        The displacement direction and E come from the robot's own simulated camera
        positions (proprioception); the elevations from the image. If the ball is not
        visible in either view, alpha and beta are NaN (the trial should approach or
        search instead); nothing is raised. The robot ends crouched.
        """
        self.stand()
        d1 = self._averaged(behaviours.look(self))
        p1 = self.robot.camera_position()
        self.crouch()
        d2 = self._averaged(behaviours.look(self))
        p2 = self.robot.camera_position()
        disp = p2 - p1
        E = float(np.linalg.norm(disp))
        direction = math.atan2(disp[1], disp[0])

        def from_displacement(elevation: float) -> float:
            return (elevation - direction + math.pi) % (2.0 * math.pi) - math.pi

        nan = float("nan")
        alpha = from_displacement(d1.elevation_rad) if d1.visible else nan
        beta = from_displacement(d2.elevation_rad) if d2.visible else nan
        self.last_acquisition = ParallaxAcquisition(
            alpha,
            beta,
            E,
            (float(p1[0]), float(p1[1])),
            (float(p2[0]), float(p2[1])),
            d1.elevation_rad,
            d2.elevation_rad,
            tuple(float(v) for v in self.world.ball_position()),
        )
        # The ball's image size in the crouched view (px, NaN if not visible): what a task
        # observes of it without taking another image (which would draw camera noise).
        self.last_size_px = d2.size_px if d2.visible else nan
        return alpha, beta, E

    def attempt_catch(self) -> bool:
        """Reach for the ball and tell from the camera whether it was touched.

        The camera images the ball in the crouch, the robot reaches and returns to the same
        crouch, and the camera images again. Success means the ball's image centre moved by
        more than `motion_threshold_px`, or the ball left the view: the paper's reward
        signal (Section IV, Fig. 6d). The physics state is never consulted.

        Returns
        -------
        bool
            False also if the ball was not visible before the reach.

        Raises
        ------
        RobotFellError
            If the robot is not upright before or after the reach.
        """
        if self.posture_name != "crouch":
            behaviours.crouch(self)
            behaviours.look(self)
        before = self.detect()
        behaviours.reach(self)
        after = self.detect()
        if not before.visible:
            return False
        if not after.visible:
            return True
        return abs(after.centroid_px - before.centroid_px) > self.motion_threshold_px

    def approach(self, steps: int) -> float:
        """Walk ``steps`` steps towards +x; return the distance walked, m. See `behaviours`."""
        return behaviours.approach(self, steps)

    def stand(self) -> None:
        """Stand up (keeps the head tilt)."""
        behaviours.stand(self)

    def crouch(self) -> None:
        """Crouch (keeps the head tilt)."""
        behaviours.crouch(self)

    def reach(self) -> None:
        """Run the reach motor program without judging it (see `behaviours.reach`)."""
        behaviours.reach(self)

    def is_upright(self) -> bool:
        """Cheap health check of the robot (a few microseconds; see `DarwinOP.is_upright`).

        The motor programs check it before and after they run and raise `RobotFellError`
        when it fails, so a fallen robot never silently goes on; `reset` stands it up.
        """
        return self.robot.is_upright()


def scene_class(body: Body | str | None = None) -> type:
    """The scene of a body's kind: `CatchScene` for a ``sagittal_humanoid``,
    `robot_bridge.mobile.DriveByScene` for a ``mobile_manipulator``."""
    body = load_body(DEFAULT_BODY if body is None else body)
    if body.kind == "mobile_manipulator":
        from robot_bridge.mobile import DriveByScene

        return DriveByScene
    return CatchScene


def _touches(
    params: HumanoidParams,
    ball_params: BallParams,
    behaviour: BehaviourParams,
    dt_s: float,
    d: float,
) -> bool:
    scene = CatchScene(
        params.tool_length_m,
        d,
        seed=0,
        step_noise=0.0,
        dt_s=dt_s,
        params=params,
        ball_params=ball_params,
        behaviour=behaviour,
    )
    behaviours.crouch(scene)
    start = scene.world.ball_position()
    try:
        behaviours.reach(scene)
    except RobotFellError:  # long tools only (docs/robot.md); judge the ball all the same
        pass
    return float(np.linalg.norm(scene.world.ball_position() - start)) > 1e-3


@functools.lru_cache(maxsize=64)
def _true_reach(
    params: HumanoidParams, ball_params: BallParams, behaviour: BehaviourParams, dt_s: float
) -> float:
    # A coarse sweep finds the farthest touched ball (the zone right at the toes may be out
    # of reach for a long tool), then bisection refines the boundary beyond it.
    grid = np.arange(max(ball_params.radius_m, 0.04), params.arm_length_m + 0.3, 0.02)
    return farthest_boundary(
        lambda d: _touches(params, ball_params, behaviour, dt_s, d), grid, 0.02
    )


def bench_attempt_catch(n: int = 20, tool_length_m: float = 0.0, seed: int = 0) -> dict[str, float]:
    """Wall time of `CatchScene.attempt_catch`, for benchmarks/bench.py.

    Parameters
    ----------
    n : int
        Number of timed attempts (half on a ball inside the reach, half beyond it).
    tool_length_m : float, m
    seed : int

    Returns
    -------
    dict
        ``mean_ms``, ``max_ms``, ``min_ms`` (wall time per attempt, ms), ``n``.
    """
    scene = CatchScene(tool_length_m, 0.2, seed=seed)
    reach = scene.true_reach_m()
    scene.crouch()
    times = []
    for i in range(n):
        scene.place_ball(reach - 0.03 if i % 2 == 0 else reach + 0.03)
        scene.step(10)
        t0 = time.perf_counter()
        scene.attempt_catch()
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    return {
        "mean_ms": float(ms.mean()),
        "max_ms": float(ms.max()),
        "min_ms": float(ms.min()),
        "n": int(n),
    }
