"""Motor programs of the robot: stand, crouch, look, approach and reach.

Each program drives the servo targets over time and steps the scene's physics; none of
them reads the ball's physical state. They act on any object with the attributes of
`robot_bridge.CatchScene` used here: ``robot`` (a `DarwinOP`), ``step(n)``, ``dt_s``,
``step_rng`` (a `numpy.random.Generator`), ``step_noise`` and ``detect()``.

Walking is quasi-static: Darwin-OP's gait is not simulated. During a step the whole robot
is carried forward, in its current posture, in small increments at walking speed while the
physics keeps running (gravity, servos, contacts), so a ball in the way of the feet is
pushed by them, and one that is not is never touched.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from robot_bridge.camera import Detection
from robot_bridge.darwin import (
    CROUCH,
    JOINT_LIMITS_RAD,
    REACH_READY,
    REACH_UP,
    STAND,
    DarwinOPParams,
    Posture,
    RobotFellError,
    forward_kinematics,
)

if TYPE_CHECKING:  # pragma: no cover
    from robot_bridge.scene import CatchScene

__all__ = [
    "BehaviourParams",
    "approach",
    "crouch",
    "look",
    "move_to",
    "reach",
    "reach_near_posture",
    "reach_swing_angle",
    "stand",
]


@dataclass(frozen=True)
class BehaviourParams:
    """Timing and sizes of the motor programs.

    Parameters
    ----------
    step_length_m : float, m, > 0
        Mean forward step (Darwin-OP walks with 20-30 mm steps).
    step_duration_s : float, s, > 0
        Duration of one step (gait period 600 ms per two steps).
    posture_time_s : float, s, > 0
        Time to change between stand and crouch.
    settle_s : float, s, >= 0
        Time to hold still after a posture change before the camera looks.
    look_time_s : float, s, > 0
        Time to turn the head towards the ball in one tracking iteration.
    look_iterations : int, >= 1
        Head-tracking iterations of `look`.
    reach_fold_s : float, s, > 0
        Rising to the near posture while the tip is brought above the toes.
    reach_descend_s : float, s, > 0
        Lowering the tip to the ground at the toes.
    reach_sweep_s : float, s, > 0
        Sweep of the tip outwards along the ground, while squatting and leaning forward,
        to the straight arm.
    reach_lift_s : float, s, > 0
        Lifting the tip off the ground at the far end.
    reach_lean_s : float, s, > 0
        Leaning back from the reach posture to the crouch, the arm raised.
    reach_arm_s : float, s, > 0
        Lowering the arm to its crouch position at the end.
    tip_clearance_m : float, m, >= 0
        Height above the ground of the hand or tool tip during the sweep.
    tip_hover_m : float, m, > tip_clearance_m
        Height of the tip above the toes before it descends; it must clear the top of a
        ball (7 cm for the 3.5 cm ball) by the tip's radius.
    """

    step_length_m: float = 0.025  # m
    step_duration_s: float = 0.3  # s
    posture_time_s: float = 0.6  # s
    settle_s: float = 0.15  # s
    look_time_s: float = 0.12  # s
    look_iterations: int = 2
    reach_fold_s: float = 0.5  # s
    reach_descend_s: float = 0.3  # s
    reach_sweep_s: float = 0.8  # s
    reach_lift_s: float = 0.25  # s
    reach_lean_s: float = 0.3  # s
    reach_arm_s: float = 0.3  # s
    tip_clearance_m: float = 0.04  # m
    tip_hover_m: float = 0.09  # m

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {f.name}={value!r}")
            if f.name in ("settle_s", "tip_clearance_m"):
                if value < 0:
                    raise ValueError(f"{f.name} must be >= 0, got {f.name}={value!r}")
            elif value <= 0:
                raise ValueError(f"{f.name} must be > 0, got {f.name}={value!r}")
        if int(self.look_iterations) != self.look_iterations:
            raise ValueError(f"look_iterations must be an integer, got {self.look_iterations!r}")
        if self.tip_hover_m <= self.tip_clearance_m:
            raise ValueError(
                "tip_hover_m must exceed tip_clearance_m, got "
                f"tip_hover_m={self.tip_hover_m!r}, tip_clearance_m={self.tip_clearance_m!r}"
            )


def _check_upright(scene: CatchScene, program: str) -> None:
    """Raise `RobotFellError` if the robot is not upright (cheap; see `DarwinOP.is_upright`)."""
    robot = scene.robot
    if not robot.is_upright():
        foot = robot.bodies["foot"]
        raise RobotFellError(
            f"the robot is not upright in {program!r} at t = {scene.time_s:.2f} s "
            f"(foot tilt {foot.angle:+.2f} rad, torso off its target by {robot.torso_tilt():+.2f} rad, "
            f"finite state: {robot.is_finite()}); call reset() to stand it up again"
        )


def _steps(scene: CatchScene, duration_s: float) -> int:
    return max(1, int(round(duration_s / scene.dt_s)))


def move_to(scene: CatchScene, posture: Posture, duration_s: float, settle_s: float = 0.0) -> None:
    """Drive the servo targets smoothly to ``posture`` over ``duration_s`` (s), then hold.

    The targets follow a smoothstep in joint space from the current targets; the servos
    track them within their speed and torque limits.
    """
    start = scene.robot.targets
    n = _steps(scene, duration_s)
    for i in range(1, n + 1):
        s = i / n
        scene.robot.set_targets(start.lerp(posture, s * s * (3.0 - 2.0 * s)))
        scene.step(1)
    if settle_s > 0:
        scene.step(_steps(scene, settle_s))


def _with_neck(posture: Posture, neck: float) -> Posture:
    return posture._replace(neck=neck)


def _change_posture(scene: CatchScene, posture: Posture, name: str) -> None:
    """Move into ``posture`` keeping the head's current tilt, checking uprightness around it."""
    _check_upright(scene, name)
    move_to(scene, _with_neck(posture, scene.robot.targets.neck), scene.behaviour.posture_time_s, scene.behaviour.settle_s)
    scene.posture_name = name
    _check_upright(scene, name)


def stand(scene: CatchScene) -> None:
    """Stand up (posture `darwin.STAND`), keeping the head's current tilt.

    Raises `RobotFellError` if the robot is not upright before or after.
    """
    _change_posture(scene, STAND, "stand")


def crouch(scene: CatchScene) -> None:
    """Crouch (posture `darwin.CROUCH`), keeping the head's current tilt.

    Raises `RobotFellError` if the robot is not upright before or after.
    """
    _change_posture(scene, CROUCH, "crouch")


#: Head pitches (rad) tried in turn when the ball is not in view.
_SEARCH_PITCHES = tuple(math.radians(d) for d in (-35.0, -62.0, -10.0, -80.0))


def look(scene: CatchScene) -> Detection:
    """Turn the head until the ball is centred in the image, and return the last detection.

    Head tracking from the image alone: the neck turns by the ball's angle from the optical
    axis, `BehaviourParams.look_iterations` times. If the ball is not in view the head tries
    a few fixed pitches. The result may be ``Detection.not_visible()``; a ball out of view
    never raises, a fallen robot raises `RobotFellError`.
    """
    robot = scene.robot
    b = scene.behaviour
    _check_upright(scene, "look")
    det = scene.detect()
    if not det.visible or det.clipped:
        for pitch in _SEARCH_PITCHES:
            torso = robot.bodies["torso"].angle
            move_to(scene, _with_neck(robot.targets, pitch - torso), b.look_time_s, b.look_time_s / 2)
            det = scene.detect()
            if det.visible and not det.clipped:
                break
        else:
            return det
    for _ in range(int(b.look_iterations)):
        error = det.elevation_rad - robot.head_pitch()
        move_to(scene, _with_neck(robot.targets, robot.targets.neck + error), b.look_time_s, b.look_time_s / 2)
        det = scene.detect()
        if not det.visible:
            break
    return det


def approach(scene: CatchScene, steps: int) -> float:
    """Walk ``steps`` steps forward (+x), standing; return the distance walked (m).

    Each step is ``step_length_m * (1 + step_noise * N(0, 1))`` long (never negative),
    drawn from the scene's ``step_rng``. See the module docstring for the quasi-static
    walk. Raises `RobotFellError` if the robot is not upright before or after a step.
    """
    if isinstance(steps, bool) or int(steps) != steps or steps < 0:
        raise ValueError(f"steps must be a non-negative integer, got steps={steps!r}")
    b = scene.behaviour
    _check_upright(scene, "approach")
    if scene.posture_name != "stand":
        stand(scene)
    n = _steps(scene, b.step_duration_s)
    walked = 0.0
    for _ in range(int(steps)):
        length = b.step_length_m * (1.0 + scene.step_noise * float(scene.step_rng.standard_normal()))
        length = max(0.0, length)
        for _ in range(n):
            scene.robot.translate(length / n)
            scene.step(1)
        walked += length
        _check_upright(scene, "approach")
    scene.step(_steps(scene, b.settle_s))
    _check_upright(scene, "approach")
    return walked


def _arm_ik(
    params: DarwinOPParams, shoulder: tuple[float, float], torso_angle: float, target: tuple[float, float]
) -> tuple[float, float]:
    """Shoulder and elbow joint angles (rad) putting the arm's tip at ``target``.

    Elbow-flexed branch (forearm turned forward of the upper arm). A target out of reach
    gives the straight arm pointing at it; one too close is moved outwards along the ground
    until the elbow's range can reach it.
    """
    lo_e, hi_e = JOINT_LIMITS_RAD["elbow"]
    l1 = params.upper_arm_length_m
    l2 = params.forearm_length_m + params.tool_length_m + _tip_radius(params)
    sx, sy = shoulder
    tx, ty = target
    h = sy - ty
    d_min = math.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * math.cos(hi_e))
    if math.hypot(tx - sx, h) < d_min:
        tx = sx + math.sqrt(max(d_min**2 - h**2, 0.0))
    dx, dy = tx - sx, ty - sy
    d = math.hypot(dx, dy)
    phi = math.atan2(dx, -dy)  # direction from hanging straight down, CCW (forward) positive
    if d >= l1 + l2:
        elbow = 0.0
    else:
        c = (d**2 - l1**2 - l2**2) / (2 * l1 * l2)
        elbow = min(hi_e, math.acos(max(-1.0, min(1.0, c))))
    upper = phi - math.atan2(l2 * math.sin(elbow), l1 + l2 * math.cos(elbow))
    return upper - torso_angle, elbow


def reach_swing_angle(scene: CatchScene) -> float:
    """Shoulder joint angle (rad) at the far end of the reach: tip `tip_clearance_m` above ground.

    The straight arm in `darwin.REACH_UP`; computed from the robot's own kinematics (arm and
    tool length), not from the ball.
    """
    p = scene.robot.params
    fk = forward_kinematics(p, REACH_UP)
    shoulder_y = float(fk["upper_arm"][0][1])
    torso = fk["torso"][1]
    length = p.arm_length_m + _tip_radius(p)
    c = (shoulder_y - scene.behaviour.tip_clearance_m) / length
    world = math.acos(min(1.0, max(-1.0, c)))  # arm angle from hanging straight down
    return world - torso  # child (arm) minus parent (torso); torso angle is negative


@functools.lru_cache(maxsize=64)
def reach_near_posture(params: DarwinOPParams, behaviour: BehaviourParams) -> tuple[Posture, float]:
    """Body posture and tip position for the start of the sweep, at the toes.

    The tip must come down above the toes (from `tip_hover_m` to `tip_clearance_m`) with
    the arm alone. Its reachable set is the ring between the folded arm (elbow at its
    limit) and the straight arm around the shoulder, about 10 cm wide with the 12 cm
    tool, so the shoulder must be at the right height: the body is chosen from the
    postures between `darwin.REACH_UP` (u = 0) and `darwin.STAND` (u = 1), and the tip's
    vertical line from 2 cm behind the toes forward: the line closest to the toes that lies
    at least 1 cm inside the ring. Pure kinematics: no ball information.

    Parameters
    ----------
    params : DarwinOPParams
    behaviour : BehaviourParams

    Returns
    -------
    posture : Posture
        Body posture (its arm angles are replaced by inverse kinematics during the reach).
    dx_m : float, m
        Horizontal position of the tip's descent line relative to the toes (<= 0).

    Notes
    -----
    For long tools (about 0.17 m and more) no line at the toes fits: the descent is
    further forward and the ground between the toes and it is not swept (docs/robot.md,
    "Known limitations").
    """
    hi_e = JOINT_LIMITS_RAD["elbow"][1]
    l1 = params.upper_arm_length_m
    l2 = params.forearm_length_m + params.tool_length_m + _tip_radius(params)
    d_min = math.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * math.cos(hi_e))
    d_max = l1 + l2
    candidates = []
    for u in np.linspace(0.0, 1.0, 41):
        body = REACH_UP.lerp(STAND, float(u))
        sx, sy = forward_kinematics(params, body)["upper_arm"][0]
        for dx in np.arange(-0.02, 0.2001, 0.005):
            x = params.ankle_to_toe_m + dx
            margin = min(
                math.hypot(x - sx, sy - behaviour.tip_hover_m) - d_min,
                d_max - math.hypot(x - sx, sy - behaviour.tip_clearance_m),
            )
            candidates.append((margin, float(u), float(dx)))
    # The descent line closest to the toes that lies well inside the ring (1 cm, for the
    # servos' lag), else the one deepest inside it.
    fitting = [c for c in candidates if c[0] >= 0.01]
    if fitting:
        best = min(fitting, key=lambda c: (max(c[2], 0.0), -c[0]))
    else:
        best = max(candidates)
    return REACH_UP.lerp(STAND, best[1]), best[2]


def reach(scene: CatchScene) -> None:
    """Reach forward and down with the arm (and tool), sweeping the ground outwards.

    Starts from the crouch (crouching first if needed) and ends in the same crouch with the
    same head tilt, so that the camera sees the ball as before unless it was touched.

    Notes
    -----
    The tip (hand or tool end) follows a path in the robot's own frame, by inverse
    kinematics of the arm while the body moves between postures:

    1. fold: rise to `reach_near_posture` and bring the tip to `tip_hover_m` above the
       toes, keeping it above any ball (`reach_fold_s`);
    2. descend to `tip_clearance_m` above the ground at the toes (`reach_descend_s`);
    3. sweep outwards along the ground while squatting and leaning into `darwin.REACH_UP`,
       to the straight arm (`reach_sweep_s`): the farthest point, which sets the reach;
    4. lift the tip off the ground (`reach_lift_s`), lean back to the crouch with the arm
       raised (`reach_lean_s`), lower the arm (`reach_arm_s`) and settle.

    Every ball the tip meets on the ground is met from behind, so it is pushed away from
    the robot, never back against its feet. No ball information is used.
    """
    b = scene.behaviour
    robot = scene.robot
    p = robot.params
    _check_upright(scene, "reach")
    if scene.posture_name != "crouch":
        crouch(scene)
    home = robot.targets
    ankle_x = float(robot.bodies["foot"].position.x)
    toe_x = ankle_x + p.ankle_to_toe_m
    near, near_dx = reach_near_posture(p, b)
    near = _with_neck(near, home.neck)
    up = _with_neck(REACH_UP, home.neck)
    far = _tip_position(p, forward_kinematics(p, up._replace(shoulder=reach_swing_angle(scene)), ankle_x))
    home_tip = _tip_position(p, forward_kinematics(p, home, ankle_x))
    hover = np.array([toe_x + near_dx, b.tip_hover_m])
    ground = np.array([toe_x + near_dx, b.tip_clearance_m])
    lifted = np.array([far[0] - b.tip_hover_m / 3, far[1] + b.tip_hover_m])
    _tip_path(scene, ankle_x, home, near, home_tip, hover, b.reach_fold_s)
    _tip_path(scene, ankle_x, near, near, hover, ground, b.reach_descend_s)
    _tip_path(scene, ankle_x, near, up, ground, far, b.reach_sweep_s)
    _tip_path(scene, ankle_x, up, up, far, lifted, b.reach_lift_s)
    move_to(scene, _with_neck(REACH_READY, home.neck), b.reach_lean_s)
    move_to(scene, home, b.reach_arm_s, b.settle_s)
    _check_upright(scene, "reach")


def _tip_path(
    scene: CatchScene,
    ankle_x: float,
    body_from: Posture,
    body_to: Posture,
    tip_from: np.ndarray,
    tip_to: np.ndarray,
    duration_s: float,
) -> None:
    """Move the body from ``body_from`` to ``body_to`` while the tip follows a straight line.

    Both follow the same smoothstep in time; the arm's joint targets come from inverse
    kinematics of the commanded body (the robot's own model, no ball information).
    """
    robot = scene.robot
    p = robot.params
    n = _steps(scene, duration_s)
    for i in range(1, n + 1):
        s = i / n
        s = s * s * (3.0 - 2.0 * s)
        body = body_from.lerp(body_to, s)
        fk = forward_kinematics(p, body, ankle_x)
        tx, ty = tip_from + (tip_to - tip_from) * s
        shoulder, elbow = _arm_ik(p, tuple(fk["upper_arm"][0]), fk["torso"][1], (tx, ty))
        robot.set_targets(body._replace(shoulder=shoulder, elbow=elbow))
        scene.step(1)


def _tip_radius(params: DarwinOPParams) -> float:
    return params.tool_radius_m if params.tool_length_m > 0 else params.limb_radius_m


def _tip_position(params: DarwinOPParams, fk) -> np.ndarray:
    pos, ang = fk["forearm"]
    length = params.forearm_length_m + params.tool_length_m + _tip_radius(params)
    return pos + np.array([math.sin(ang) * length, -math.cos(ang) * length])
