"""`DriveByScene`: a wheeled mobile manipulator (Hello Robot Stretch) and a red ball, in the
top view, with the catch-trial procedure of the paper done the way this body can.

The robot drives along its heading with the ball ahead and to its right. Its parallax is
the lateral motion parallax of driving past the ball, with the head panned towards it (a
fly's is its walk): it takes the first view where the ball's bearing from the direction
of travel reaches ``DriveMotion.acquire_bearing_deg``, drives on by the baseline E
(``parallax_drive_m``) and takes the second. The PB gets the two angles from the
displacement direction, as on every body. Its reach is the arm extended across the
direction of travel: it drives on until the ball is abeam of the gripper and telescopes
the arm out and back; the camera judges whether the ball moved. An approach (a give-up)
is a sidestep towards the ball: a quarter turn, a drive of ``step_length_m`` per step,
a quarter turn back. Why the top view is this body's plane: docs/bodies.md.

The scene offers what `robot_bridge.tasks.catch.ReachTrial` and the catch experiment use
of a `~robot_bridge.CatchScene` (the senses, the motor programs, the ground truth), so the
same task, agent and experiment run on it. Distances of the ball are measured across the
direction of travel from the fingertips of the retracted arm (the tool's tip with a
tool): the nearest point of the body on the arm's side, as a humanoid's are from its toes.
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np
import pymunk

from cx_bodysize.validation import check_int
from robot_bridge import stepper
from robot_bridge.bodies import Body, load_body
from robot_bridge.camera import CameraParams, Detection
from robot_bridge.drive import DriveMotion, MobileParams
from robot_bridge.ground_truth import farthest_boundary
from robot_bridge.scene_base import ParallaxAcquisition, SceneBase
from robot_bridge.world import BallParams

__all__ = ["DriveByScene"]

#: The farthest a visual servo drives before the ball counts as lost, m.
MAX_SERVO_M = 10.0


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class DriveByScene(SceneBase):
    """A mobile manipulator driving past a red ball, in the top view (see the module).

    Parameters
    ----------
    tool_length_m : float, m, in [0, 0.5]
        A stick in the gripper; 0 without, 0.12 the paper's tool.
    ball_distance_m : float, m, >= ball radius
        The first ball, across the direction of travel from the retracted fingertips.
    seed : int, numpy.random.SeedSequence or None
        Seeds the drive noise and the camera noise (independent streams).
    centroid_noise_px : float, px, >= 0
        Gaussian noise on the ball's image centre, on each image axis.
    step_noise : float, >= 0
        Relative standard deviation of an open-loop drive (a sidestep, the last drive before
        the reach; the baseline E is driven on odometry, exact); 0 also makes the turns
        exact.
    motion_threshold_px : float, px, > 0
        The camera judges the ball touched if its image centre moved by more than this.
    frames_per_look : int, >= 1
        Frames averaged for each view of a parallax acquisition.
    dt_s : float, s, > 0
        Physics step of the reach.
    params, camera_params, ball_params, behaviour :
        The body's (`robot_bridge.bodies.load_body`) unless given.
    body : Body or str
        The robot (a ``mobile_manipulator``), ``hello_robot_stretch`` if omitted.
    """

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
        params: MobileParams | None = None,
        camera_params: CameraParams | None = None,
        ball_params: BallParams | None = None,
        behaviour: DriveMotion | None = None,
        body: Body | str | None = None,
    ) -> None:
        self.body = load_body("hello_robot_stretch" if body is None else body)
        if self.body.kind != "mobile_manipulator":
            raise ValueError(
                f"DriveByScene.body must be a mobile_manipulator, got {self.body.name} "
                f"({self.body.kind}); a humanoid's scene is robot_bridge.CatchScene"
            )
        self._configure(
            self.body,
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
        c = self.camera_params
        # The other image axis (the camera is mounted on its side: its rows are vertical).
        self._f_other = (c.width_px / 2) / math.tan(math.radians(c.hfov_deg) / 2)
        self.last_size_px = float("nan")
        self.reset()

    # --- set-up ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the start: at the origin heading +x, the arm in, the first ball."""
        ss = (
            self.seed
            if isinstance(self.seed, np.random.SeedSequence)
            else np.random.SeedSequence(self.seed)
        )
        step_ss, cam_ss = ss.spawn(2)
        self.step_rng = np.random.default_rng(step_ss)
        self.camera.rng = np.random.default_rng(cam_ss)
        self.time_s = 0.0
        self._arm_stepper: stepper.ArmStepper | None = None
        self.pose = [0.0, 0.0, 0.0]  # x, y (m), heading (rad)
        self.pan_rad = -math.radians(self.behaviour.place_bearing_deg)
        self.extension_m = 0.0
        self.posture_name = "stand"
        self.last_acquisition = None
        self._build_space()
        self.place_ball(self.initial_ball_distance_m)
        self.robot = SimpleNamespace(
            toe_x=lambda: self.pose[0], camera_position=self.camera_position
        )

    def _build_space(self) -> None:
        p, b = self.params, self.ball_params
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)  # the top view: the floor holds the ball
        self.space.collision_slop = 5e-4
        self.arm = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        # Capsules whose rounded ends stop at the fingertips and at the tool's tip.
        r = p.gripper_width_m / 2
        gripper = pymunk.Segment(self.arm, (0.0, -r), (0.0, r - p.gripper_length_m), r)
        shapes = [gripper]
        if p.tool_length_m > 0:
            tip = p.gripper_length_m + p.tool_length_m - p.tool_radius_m
            shapes.append(
                pymunk.Segment(self.arm, (0.0, -p.gripper_length_m), (0.0, -tip), p.tool_radius_m)
            )
        for s in shapes:
            s.friction = 0.5
        ball = pymunk.Body(b.mass_kg, pymunk.moment_for_circle(b.mass_kg, 0, b.radius_m))
        shape = pymunk.Circle(ball, b.radius_m)
        shape.friction, shape.elasticity = b.friction, b.elasticity
        self.space.add(self.arm, *shapes, ball, shape)
        self.world = SimpleNamespace(
            ball=ball, radius_m=b.radius_m, ball_position=lambda: np.array(ball.position)
        )
        self._place_arm()

    def _to_world(self, x: float, y: float) -> np.ndarray:
        bx, by, h = self.pose
        c, s = math.cos(h), math.sin(h)
        return np.array([bx + c * x - s * y, by + s * x + c * y])

    def _place_arm(self) -> None:
        p = self.params
        self.arm.position = tuple(self._to_world(p.arm_x_m, p.arm_root_y_m - self.extension_m))
        self.arm.angle = self.pose[2]
        self.arm.velocity = (0.0, 0.0)
        self.space.reindex_shapes_for_body(self.arm)

    def place_ball(self, distance_m: float) -> None:
        """A new ball at rest, ``distance_m`` (m) across the direction of travel from the
        retracted fingertips, ahead at ``DriveMotion.place_bearing_deg`` from the camera."""
        d = self._check_ball_distance(distance_m)
        p = self.params
        lateral = p.camera_y_m - (p.tip_retracted_y_m - d)  # right of the camera, m
        ahead = lateral / math.tan(math.radians(self.behaviour.place_bearing_deg))
        ball = self.world.ball
        ball.position = tuple(self._to_world(p.camera_x_m + ahead, p.tip_retracted_y_m - d))
        ball.velocity, ball.angular_velocity = (0.0, 0.0), 0.0
        self.space.reindex_shapes_for_body(ball)
        self.posture_name = "new ball"  # the stance is where this ball is at the bearing

    # --- ground truth (evaluation only) ----------------------------------------------------
    def _in_base(self, xy) -> np.ndarray:
        bx, by, h = self.pose
        dx, dy = xy[0] - bx, xy[1] - by
        c, s = math.cos(h), math.sin(h)
        return np.array([c * dx + s * dy, -s * dx + c * dy])

    @property
    def ball_distance_m(self) -> float:
        """The ball across the direction of travel from the retracted fingertips, m."""
        return float(self.params.tip_retracted_y_m - self._in_base(self.world.ball.position)[1])

    def camera_position(self) -> np.ndarray:
        """The camera in the top view, m (proprioception)."""
        return self._to_world(self.params.camera_x_m, self.params.camera_y_m)

    def camera_to_ball_m(self) -> float:
        """Distance from the camera, in the top view, to the ball centre, m (ground truth)."""
        return float(np.linalg.norm(self.world.ball_position() - self.camera_position()))

    def true_reach_m(self) -> float:
        """The largest distance (m) at which the reach touches a ball abeam of the gripper:
        a sweep (2 cm) and bisection (0.5 mm) on throw-away scenes, contact judged from the
        physics (the ball moved by more than 1 mm). For evaluation only."""
        return _true_reach(self.body, self.params, self.ball_params, self.behaviour, self.dt_s)

    # --- sensing ---------------------------------------------------------------------------
    def _apparent_radius(self) -> float:
        # The camera is camera_height_m above the ball: its image is that of the ball at the
        # 3-D distance, drawn in the top view at the horizontal distance.
        d2 = max(self.camera_to_ball_m(), 1e-9)
        d3 = math.hypot(d2, self.params.camera_height_m)
        return self.ball_params.radius_m * d2 / d3

    def detect(self) -> Detection:
        """Image the scene from the camera, panned as it is now; the ball's detection
        (``elevation_rad``: the ball's direction in the top view, rad)."""
        lo, hi = self.params.pan_limits_rad
        self.pan_rad = min(max(self.pan_rad, lo), hi)
        return self.camera.look(
            self.camera_position(),
            self.pose[2] + self.pan_rad,
            self.world.ball_position(),
            self._apparent_radius(),
        )

    def _search(self) -> Detection:
        """Scan the pan range, the right side first, a field of view at a time, until the
        ball is seen; the detection (not visible if it is nowhere)."""
        lo, hi = self.params.pan_limits_rad
        width = 0.8 * math.radians(self.camera_params.vfov_deg)
        right = np.arange(0.0, lo, -width)
        left = np.arange(width, hi, width)
        for pan in (*right, *left):
            self.pan_rad = float(pan)
            self.time_s += 1.0 / self.behaviour.frame_rate_hz
            det = self.detect()
            if det.visible:
                return det
        return det

    def look(self) -> Detection:
        """Pan the head until the ball is centred (searching for it if it is out of the
        image, then two iterations); the last detection."""
        det = self.detect()
        if not det.visible:
            det = self._search()
        for _ in range(2):
            if not det.visible:
                return det
            self.pan_rad = _wrap(det.elevation_rad - self.pose[2])
            det = self.detect()
        return det

    @property
    def ball_visible(self) -> bool:
        """Whether the camera sees the ball now."""
        return self.detect().visible

    @property
    def ball_size_px(self) -> float:
        """Apparent size of the ball in the current image, px (NaN if not visible)."""
        return self.detect().size_px

    def _bearing(self, det: Detection) -> float:
        """The ball's bearing to the right of the heading, rad."""
        return _wrap(self.pose[2] - det.elevation_rad)

    def _image_point(self) -> tuple[float, float] | None:
        """The ball's image centre on both axes (px), the head held still; None unseen."""
        det = self.detect()
        if not det.visible:
            return None
        depression = math.atan2(self.params.camera_height_m, self.camera_to_ball_m())
        row = self._f_other * math.tan(depression - self._tilt)
        if self.centroid_noise_px > 0:
            row += float(self.camera.rng.normal(0.0, self.centroid_noise_px))
        return det.centroid_px, row

    # --- motor programs ----------------------------------------------------------------------
    def _noisy(self, length: float) -> float:
        if self.step_noise <= 0:
            return length
        return length * max(0.0, 1.0 + float(self.step_rng.normal(0.0, self.step_noise)))

    def _drive(self, distance_m: float, track: bool = True) -> None:
        """Drive ``distance_m`` along the heading (negative: back up), the head tracking the
        ball once a frame (``track``)."""
        m = self.behaviour
        frames = max(1, math.ceil(abs(distance_m) * m.frame_rate_hz / m.drive_speed_m_s))
        h = self.pose[2]
        for _ in range(frames if track else 1):
            step = distance_m / (frames if track else 1)
            self.pose[0] += step * math.cos(h)
            self.pose[1] += step * math.sin(h)
            if track:
                det = self.detect()
                if det.visible:
                    self.pan_rad = _wrap(det.elevation_rad - h)
        self.time_s += abs(distance_m) / m.drive_speed_m_s
        self._place_arm()

    def _turn(self, angle_rad: float) -> None:
        if self.step_noise > 0:
            angle_rad += math.radians(self.behaviour.heading_noise_deg) * float(
                self.step_rng.normal()
            )
        self.pose[2] = _wrap(self.pose[2] + angle_rad)
        self.time_s += abs(angle_rad) / self.behaviour.turn_speed_rad_s
        self._place_arm()

    def _servo_to_bearing(self, target_rad: float) -> None:
        """Drive (back up first if past it) until the ball's bearing reaches ``target_rad``,
        looking once a frame."""
        m = self.behaviour
        chunk = m.drive_speed_m_s / m.frame_rate_hz
        travelled = 0.0
        for direction, past in (
            (-1.0, lambda b: b <= target_rad),
            (1.0, lambda b: b >= target_rad),
        ):
            while True:
                det = self.look()
                if not det.visible:
                    raise RuntimeError("the ball is out of view; the trial cannot be run")
                if past(self._bearing(det)):
                    break
                self._drive(direction * chunk, track=False)
                travelled += chunk
                if travelled > MAX_SERVO_M:
                    raise RuntimeError(
                        f"the ball's bearing did not reach {math.degrees(target_rad):.0f} deg "
                        f"within {MAX_SERVO_M} m of driving; the trial cannot be run"
                    )

    def stand(self) -> None:
        """The stance of a parallax acquisition: the arm in, where the ball's bearing has
        just reached ``acquire_bearing_deg`` (driving or backing up to it, unless there)."""
        if self.extension_m > 0:
            self._extend(0.0)
        if self.posture_name != "stand":
            self._servo_to_bearing(self.behaviour.acquire_bearing_rad)
        self.posture_name = "stand"

    def acquire_parallax(self) -> tuple[float, float, float]:
        """The first view at the stance, a drive of E past the ball, the second view: the
        angles from the displacement direction (rad, signed) and E (m), as
        `CatchScene.acquire_parallax` (NaN angles if the ball is unseen)."""
        self.stand()
        self.time_s += self.behaviour.settle_s
        d1 = self._averaged(self.look())
        p1 = self.camera_position()
        # The baseline is driven on the wheels' odometry, closed loop: exact (a k = D/E of
        # one distance must not vary with E; docs/bodies.md, "Hello Robot Stretch").
        self._drive(self.behaviour.parallax_drive_m)
        self.time_s += self.behaviour.settle_s
        d2 = self._averaged(self.look())
        p2 = self.camera_position()
        self.posture_name = "parallax"
        disp = p2 - p1
        E = float(np.linalg.norm(disp))
        direction = math.atan2(disp[1], disp[0])
        nan = float("nan")
        alpha = _wrap(d1.elevation_rad - direction) if d1.visible else nan
        beta = _wrap(d2.elevation_rad - direction) if d2.visible else nan
        self.last_acquisition = ParallaxAcquisition(
            alpha,
            beta,
            E,
            (float(p1[0]), float(p1[1])),
            (float(p2[0]), float(p2[1])),
            d1.elevation_rad,  # the ball's direction in the top view at each view
            d2.elevation_rad,
            tuple(float(v) for v in self.world.ball_position()),
        )
        self.last_size_px = d2.size_px if d2.visible else nan
        return alpha, beta, E

    def _extend(self, target_m: float) -> None:
        """Telescope the arm to ``target_m`` at the arm's speed, in the physics: in C
        (`robot_bridge.stepper.ArmStepper`, the same state bit for bit) where it can be,
        else step by step in Python; at most `_arm_step_limit` steps."""
        speed = self.behaviour.arm_speed_m_s
        ball = self.world.ball
        decay = math.exp(-self.ball_params.rolling_decay_per_s * self.dt_s)
        start = self.extension_m
        limit = _arm_step_limit(abs(target_m - start), speed * self.dt_s)
        taken = 0
        while abs(target_m - self.extension_m) > 1e-12:
            if taken >= limit:
                raise RuntimeError(
                    f"the arm did not get from {start} m to {target_m} m in {limit} steps of "
                    f"{self.dt_s} s at {speed} m/s: it is {self.extension_m} m out"
                )
            done = self._compiled_extend(target_m, speed, decay, limit - taken)
            if done is not None:
                taken += done
                continue
            step = min(speed * self.dt_s, abs(target_m - self.extension_m))
            sign = 1.0 if target_m > self.extension_m else -1.0
            h = self.pose[2]
            v = sign * step / self.dt_s
            # out is -y in the base's frame
            self.arm.velocity = (v * math.sin(h), -v * math.cos(h))
            self.space.step(self.dt_s)
            self.extension_m += sign * step
            ball.velocity = (ball.velocity[0] * decay, ball.velocity[1] * decay)
            ball.angular_velocity *= decay
            self.time_s += self.dt_s
            taken += 1
        self._place_arm()

    def _compiled_extend(self, target_m: float, speed: float, decay: float, max_steps: int):
        """At most ``max_steps`` steps of `_extend`'s loop in C; the steps taken, or None
        where they cannot be had (no library, ``CX_BODYSIZE_FAST_STEP=0``, a space whose
        ``step`` does more than ``cpSpaceStep``): then the loop goes on in Python."""
        arm = self._arm_stepper
        if arm is None or (arm.space, arm.arm, arm.ball) != (self.space, self.arm, self.world.ball):
            arm = self._arm_stepper = stepper.ArmStepper(self.space, self.arm, self.world.ball)
        h = self.pose[2]
        done = arm.extend(
            self.dt_s,
            speed,
            target_m,
            math.sin(h),
            math.cos(h),
            decay,
            self.extension_m,
            self.time_s,
            max_steps,
        )
        if done is None:
            return None
        taken, self.extension_m, self.time_s = done
        return taken

    def reach(self) -> None:
        """Extend the arm fully and take it back in (the ball is not judged)."""
        self._extend(self.params.arm_travel_m)
        self._extend(0.0)
        self.posture_name = "reach"

    def attempt_catch(self) -> bool:
        """Drive on until the ball is abeam of the gripper, reach, and judge from the camera
        whether the ball moved (by more than `motion_threshold_px` on the image, or out of
        view). The physics state is never consulted."""
        self._servo_to_bearing(math.pi / 2)  # abeam of the camera
        p = self.params
        self._drive(self._noisy(p.camera_x_m - p.arm_x_m))  # on to the gripper's line
        det = self.look()
        if not det.visible:
            return False
        # The head tilts until the ball is centred on the image's other axis: the tilt a
        # visual servo on that axis settles at (not stepped through frame by frame).
        self._tilt = math.atan2(p.camera_height_m, self.camera_to_ball_m())
        before = self._image_point()
        self.reach()
        after = self._image_point()
        if before is None:
            return False
        if after is None:
            return True
        return math.dist(before, after) > self.motion_threshold_px

    def approach(self, steps: int) -> float:
        """Sidestep ``steps`` steps towards the ball: a quarter turn to the right, a drive,
        a quarter turn back; the distance driven, m."""
        steps = check_int("DriveByScene", "steps", steps, ge=0)
        if steps == 0:
            return 0.0
        if self.extension_m > 0:
            self._extend(0.0)
        distance = self._noisy(steps * self.behaviour.step_length_m)
        self._turn(-math.pi / 2)
        self._drive(distance)
        self._turn(math.pi / 2)
        self.posture_name = "approach"
        return distance

    def is_upright(self) -> bool:
        """A wheeled base does not fall: always True."""
        return True


def _arm_step_limit(distance_m: float, step_m: float) -> int:
    """The most physics steps `DriveByScene._extend` takes over ``distance_m`` (m) at
    ``step_m`` (m) a step: the full steps and a partial one (the ceiling), and two more for
    the rounding of the extension summed step by step."""
    if not (step_m > 0 and math.isfinite(step_m) and math.isfinite(distance_m)):
        raise ValueError(
            f"the arm's step must be a finite distance > 0 over a finite distance, got "
            f"{step_m!r} m over {distance_m!r} m"
        )
    return math.ceil(distance_m / step_m) + 2


def _touches(body, params, ball_params, motion, dt_s, d) -> bool:
    scene = DriveByScene(
        params.tool_length_m,
        d,
        seed=0,
        step_noise=0.0,
        dt_s=dt_s,
        params=params,
        ball_params=ball_params,
        behaviour=motion,
        body=body,
    )
    ball = scene.world.ball
    ball.position = tuple(scene._to_world(params.arm_x_m, params.tip_retracted_y_m - d))
    scene.space.reindex_shapes_for_body(ball)
    start = scene.world.ball_position()
    scene.reach()
    return float(np.linalg.norm(scene.world.ball_position() - start)) > 1e-3


@functools.lru_cache(maxsize=64)
def _true_reach(body, params, ball_params, motion, dt_s) -> float:
    grid = np.arange(ball_params.radius_m, params.arm_length_m + 0.3, 0.02)
    return farthest_boundary(
        lambda d: _touches(body, params, ball_params, motion, dt_s, d), grid, 0.02
    )
