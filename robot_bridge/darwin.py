"""The Darwin-OP body: its parameters, postures and the articulated pymunk model.

The robot lives in the sagittal plane: it faces +x, the ground is the line y = 0, y is up,
and every quantity is in SI units (m, kg, s, rad). The two legs are lumped into one leg
and the two arms into one arm (each with twice the mass of one side), because in a side
view they coincide; the reaching arm carries the optional tool.

Chain of bodies (parent -> child, joint at the child's origin)::

    foot -ankle-> shank -knee-> thigh -hip-> torso -neck-> head (camera)
                                              torso -shoulder-> upper arm -elbow-> forearm (+tool)

Every joint is a `pymunk.PivotJoint` driven as a servo: a `pymunk.SimpleMotor` whose rate is
set each physics step from the position error (a proportional position loop with a speed
and torque limit, as a Dynamixel MX-28 runs), and a `pymunk.RotaryLimitJoint` for the
mechanical range. All robot shapes share one `pymunk.ShapeFilter(group=...)`, so the robot
never collides with itself.

Angles: a body's pymunk angle is counter-clockwise positive. A joint angle is the child's
angle minus the parent's. `Posture.from_leans` builds joint angles from the more readable
world leans (shank forward, thigh backward, torso forward, head pitch, arm forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
import pymunk

__all__ = [
    "CROUCH",
    "JOINTS",
    "JOINT_LIMITS_RAD",
    "REACH_DOWN",
    "REACH_READY",
    "REACH_UP",
    "ROBOT_GROUP",
    "STAND",
    "DarwinOP",
    "DarwinOPParams",
    "Posture",
    "RobotFellError",
    "add_limb",
    "forward_kinematics",
]

class RobotFellError(RuntimeError):
    """The robot is no longer upright: a motor program refuses to go on.

    Raised by the motor programs in `robot_bridge.behaviours` (and so by
    `CatchScene.acquire_parallax`, `attempt_catch`, `approach`, ...) when
    `DarwinOP.is_upright` fails, so that a closed loop never learns from a fallen robot.
    `CatchScene.reset` puts the robot back on its feet.
    """


#: Collision group shared by every robot shape, so that parts never collide with each other.
ROBOT_GROUP = 1

#: Joint names, in the order of `Posture`'s fields.
JOINTS = ("ankle", "knee", "hip", "neck", "shoulder", "elbow")

#: Mechanical range of each joint, rad (child angle minus parent angle).
JOINT_LIMITS_RAD = {
    "ankle": (-1.4, 1.0),
    "knee": (-0.1, 2.6),
    "hip": (-2.9, 0.6),
    "neck": (-1.9, 0.8),
    "shoulder": (-1.0, 3.4),
    "elbow": (-0.3, 2.4),
}


@dataclass(frozen=True)
class DarwinOPParams:
    """Dimensions, masses and servos of the sagittal Darwin-OP model.

    Lengths follow the ROBOTIS Darwin-OP manual and framework kinematics (DESIGN.md,
    "Reference facts"); masses are the per-link masses of the ROBOTIS model summed over
    the left and right sides (total 2.94 kg, manual: 2.9 kg). Foot size and limb radii are
    this model's choices (docs/robot.md).

    Parameters
    ----------
    foot_length_m : float, m, > 0
        Sole length, heel to toe.
    ankle_to_toe_m : float, m, in (0, foot_length_m)
        Horizontal distance from the ankle axis to the toes.
    ankle_height_m : float, m, > 0
        Ankle axis above the sole (manual: 33.5 mm).
    foot_thickness_m : float, m, in (0, ankle_height_m]
        Height of the foot plate's collision box.
    shank_length_m, thigh_length_m : float, m, > 0
        Knee to ankle and hip to knee (manual: 93 mm each).
    hip_to_torso_frame_m : float, m, > 0
        Hip axis below the torso frame (manual: 96 mm).
    neck_above_torso_frame_m : float, m, > 0
        Neck tilt axis above the torso frame (manual: 76.5 mm).
    shoulder_above_torso_frame_m : float, m
        Shoulder axis above the torso frame (manual: 26 mm; its 82 mm sideways offset
        vanishes in the side view).
    camera_offset_m : float, m, > 0
        Camera ahead of the neck tilt axis, along the head's line of sight (manual: 33.2 mm).
    upper_arm_length_m, forearm_length_m : float, m, > 0
        Shoulder to elbow (60 mm) and elbow to hand tip (129 mm).
    tool_length_m : float, m, in [0, 0.5]
        Length of the stick fixed to the end of the forearm; 0 for no tool, 0.12 in the
        paper.
    limb_radius_m : float, m, > 0
        Radius of the capsules of shank, thigh and arm segments.
    tool_radius_m : float, m, > 0
        Radius of the tool's capsule.
    torso_depth_m : float, m, > 0
        Front-to-back size of the torso box.
    foot_mass_kg, shank_mass_kg, thigh_mass_kg, torso_mass_kg, head_mass_kg,
    upper_arm_mass_kg, forearm_mass_kg, tool_mass_kg : float, kg, > 0
        Link masses, both sides summed. The torso includes the pelvis and hip servos, the
        foot the ankle servos.
    torso_com_m : float, m
        Torso centre of mass above the hip axis, along the torso.
    servo_gain_per_s : float, 1/s, > 0
        Proportional position gain: commanded speed = gain * position error.
    servo_max_speed_rad_s : float, rad/s, > 0
        Speed limit of a servo.
    servo_max_torque_nm : float, N m, > 0
        Torque limit of one servo (MX-28 stall torque 2.5 N m at 12 V); lumped joints have
        two servos.
    arm_max_torque_nm : float, N m, > 0
        Torque limit of the (lumped) shoulder and elbow: the arm is run compliant, as
        Dynamixel servos allow, so that pressing on a ball cannot lever the robot over.
    foot_friction : float, >= 0
        Coulomb friction coefficient of the sole (pymunk's shape friction).
    """

    foot_length_m: float = 0.104  # m, heel to toe
    ankle_to_toe_m: float = 0.060  # m
    ankle_height_m: float = 0.0335  # m, ROBOTIS manual
    foot_thickness_m: float = 0.020  # m
    shank_length_m: float = 0.093  # m, ROBOTIS manual
    thigh_length_m: float = 0.093  # m, ROBOTIS manual
    hip_to_torso_frame_m: float = 0.096  # m, ROBOTIS manual
    neck_above_torso_frame_m: float = 0.0765  # m, ROBOTIS manual
    shoulder_above_torso_frame_m: float = 0.026  # m, ROBOTIS manual
    camera_offset_m: float = 0.0332  # m, ROBOTIS manual
    upper_arm_length_m: float = 0.060  # m, ROBOTIS manual
    forearm_length_m: float = 0.129  # m, ROBOTIS manual
    tool_length_m: float = 0.0  # m, 0.12 in the paper
    limb_radius_m: float = 0.012  # m
    tool_radius_m: float = 0.008  # m
    torso_depth_m: float = 0.070  # m
    foot_mass_kg: float = 0.49  # kg, 2 x (foot 0.079 + ankle 0.167)
    shank_mass_kg: float = 0.14  # kg, 2 x 0.070
    thigh_mass_kg: float = 0.24  # kg, 2 x 0.119
    torso_mass_kg: float = 1.365  # kg, body 0.975 + 2 x (hip 0.167 + 0.028)
    head_mass_kg: float = 0.18  # kg, neck + head
    upper_arm_mass_kg: float = 0.41  # kg, 2 x (shoulder 0.011 + upper arm 0.194)
    forearm_mass_kg: float = 0.118  # kg, 2 x 0.059
    tool_mass_kg: float = 0.02  # kg
    torso_com_m: float = 0.064  # m above the hip axis
    servo_gain_per_s: float = 40.0  # 1/s
    servo_max_speed_rad_s: float = 8.0  # rad/s
    servo_max_torque_nm: float = 2.5  # N m, MX-28 stall torque
    arm_max_torque_nm: float = 0.7  # N m, compliant arm: shoulder and elbow, both sides
    foot_friction: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{f.name} must be a number, got {f.name}={value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{f.name} must be finite, got {f.name}={value!r}")
        nonneg = ("tool_length_m", "foot_friction", "shoulder_above_torso_frame_m", "torso_com_m")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in nonneg:
                if value < 0:
                    raise ValueError(f"{f.name} must be >= 0, got {f.name}={value!r}")
            elif value <= 0:
                raise ValueError(f"{f.name} must be > 0, got {f.name}={value!r}")
        if self.tool_length_m > 0.5:
            raise ValueError(
                f"tool_length_m must be at most 0.5 m, got tool_length_m={self.tool_length_m!r}"
            )
        if not self.ankle_to_toe_m < self.foot_length_m:
            raise ValueError(
                "ankle_to_toe_m must be less than foot_length_m, got "
                f"ankle_to_toe_m={self.ankle_to_toe_m!r}, foot_length_m={self.foot_length_m!r}"
            )
        if self.foot_thickness_m > self.ankle_height_m:
            raise ValueError(
                "foot_thickness_m must not exceed ankle_height_m, got "
                f"foot_thickness_m={self.foot_thickness_m!r}"
            )
        if self.shoulder_above_torso_frame_m >= self.neck_above_torso_frame_m:
            raise ValueError(
                "shoulder_above_torso_frame_m must lie below the neck, got "
                f"shoulder_above_torso_frame_m={self.shoulder_above_torso_frame_m!r}"
            )

    @property
    def arm_length_m(self) -> float:
        """Shoulder to the end of the hand or tool, in m (without capsule radius)."""
        return self.upper_arm_length_m + self.forearm_length_m + self.tool_length_m

    @property
    def total_mass_kg(self) -> float:
        """Mass of the whole robot including the tool if any, in kg."""
        m = (
            self.foot_mass_kg
            + self.shank_mass_kg
            + self.thigh_mass_kg
            + self.torso_mass_kg
            + self.head_mass_kg
            + self.upper_arm_mass_kg
            + self.forearm_mass_kg
        )
        return m + (self.tool_mass_kg if self.tool_length_m > 0 else 0.0)


class Posture(NamedTuple):
    """Joint angles of the robot, rad (child body angle minus parent body angle).

    Attributes
    ----------
    ankle, knee, hip, neck, shoulder, elbow : float, rad
        See `JOINT_LIMITS_RAD` for their ranges.
    """

    ankle: float
    knee: float
    hip: float
    neck: float
    shoulder: float
    elbow: float

    @classmethod
    def from_leans(
        cls,
        shank_deg: float,
        thigh_deg: float,
        torso_deg: float,
        head_pitch_deg: float,
        arm_deg: float,
        elbow_deg: float = 0.0,
    ) -> Posture:
        """Joint angles from world leans with the foot flat on the ground.

        Parameters
        ----------
        shank_deg : float, deg
            Shank tilt from vertical, positive with the knee ahead of the ankle.
        thigh_deg : float, deg
            Thigh tilt from vertical, positive with the hip behind the knee.
        torso_deg : float, deg
            Torso tilt from vertical, positive leaning forward.
        head_pitch_deg : float, deg
            Camera axis from horizontal, positive up.
        arm_deg : float, deg
            Upper arm from hanging straight down, positive swung forward.
        elbow_deg : float, deg
            Forearm relative to the upper arm, positive bent forward.

        Returns
        -------
        Posture
        """
        a, b, t, p, s = (math.radians(v) for v in (shank_deg, thigh_deg, torso_deg, head_pitch_deg, arm_deg))
        return cls(
            ankle=-a, knee=a + b, hip=-t - b, neck=p + t, shoulder=s + t, elbow=math.radians(elbow_deg)
        )

    def lerp(self, other: Posture, s: float) -> Posture:
        """Linear interpolation in joint space, ``s`` in [0, 1] (0 gives self)."""
        return Posture(*(a + (b - a) * s for a, b in zip(self, other, strict=True)))


#: Upright stance, knees slightly bent as Darwin-OP stands ready to walk, head looking down,
#: forearm held forward so that a tool clears the ground.
STAND = Posture.from_leans(8.0, 8.0, 0.0, -35.0, 0.0, 90.0)
#: The crouch that creates the parallax baseline: knees bent, hips back, torso upright.
CROUCH = Posture.from_leans(45.0, 75.0, 30.0, -30.0, 0.0, 90.0)
#: The crouch with the arm raised forward and straight: the reach leans back into it at the end.
REACH_READY = Posture.from_leans(45.0, 75.0, 30.0, -30.0, 110.0)
#: Reach posture, arm raised forward: squat and lean forward. `behaviours.reach` sweeps the
#: tip out along the ground into this body posture, ending with the straight arm.
REACH_UP = Posture.from_leans(30.0, 92.0, 70.0, -40.0, 110.0)
#: Reach posture at the far end, the arm forward and down. The behaviour lowers the
#: arm further, until its tip is just above the ground, whatever the tool's length.
REACH_DOWN = Posture.from_leans(30.0, 92.0, 70.0, -40.0, 45.0)


def _rot(v: tuple[float, float], angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def forward_kinematics(
    params: DarwinOPParams, posture: Posture, ankle_x_m: float = 0.0
) -> dict[str, tuple[np.ndarray, float]]:
    """World pose of every body with the foot flat on the ground.

    Parameters
    ----------
    params : DarwinOPParams
    posture : Posture
        Joint angles, rad.
    ankle_x_m : float, m
        Horizontal position of the ankle axis.

    Returns
    -------
    dict
        Body name -> (origin position, shape (2,), m; angle, rad). The origin of each body
        is its joint with the parent (the foot's is the ankle).
    """
    p = params
    out: dict[str, tuple[np.ndarray, float]] = {}
    th_foot = 0.0
    ankle = np.array([ankle_x_m, p.ankle_height_m])
    out["foot"] = (ankle, th_foot)
    th_shank = th_foot + posture.ankle
    out["shank"] = (ankle, th_shank)
    knee = ankle + _rot((0.0, p.shank_length_m), th_shank)
    th_thigh = th_shank + posture.knee
    out["thigh"] = (knee, th_thigh)
    hip = knee + _rot((0.0, p.thigh_length_m), th_thigh)
    th_torso = th_thigh + posture.hip
    out["torso"] = (hip, th_torso)
    neck = hip + _rot((0.0, p.hip_to_torso_frame_m + p.neck_above_torso_frame_m), th_torso)
    out["head"] = (neck, th_torso + posture.neck)
    shoulder = hip + _rot((0.0, p.hip_to_torso_frame_m + p.shoulder_above_torso_frame_m), th_torso)
    th_ua = th_torso + posture.shoulder
    out["upper_arm"] = (shoulder, th_ua)
    elbow = shoulder + _rot((0.0, -p.upper_arm_length_m), th_ua)
    out["forearm"] = (elbow, th_ua + posture.elbow)
    return out


def _body_specs(p: DarwinOPParams) -> dict[str, dict]:
    """Mass, local centre of mass and moment of each body (local frame at its origin)."""
    heel = p.ankle_to_toe_m - p.foot_length_m
    sole = -p.ankle_height_m
    foot_box = [
        (heel, sole),
        (p.ankle_to_toe_m, sole),
        (p.ankle_to_toe_m, sole + p.foot_thickness_m),
        (heel, sole + p.foot_thickness_m),
    ]
    torso_h = p.hip_to_torso_frame_m + p.neck_above_torso_frame_m
    half_d = p.torso_depth_m / 2
    torso_box = [(-half_d, 0.0), (half_d, 0.0), (half_d, torso_h), (-half_d, torso_h)]
    head_box = [(-0.030, -0.012), (0.040, -0.012), (0.040, 0.055), (-0.030, 0.055)]
    forearm_mass = p.forearm_mass_kg
    forearm_com = -p.forearm_length_m / 2
    if p.tool_length_m > 0:
        tool_com = -p.forearm_length_m - p.tool_length_m / 2
        total = forearm_mass + p.tool_mass_kg
        forearm_com = (forearm_mass * forearm_com + p.tool_mass_kg * tool_com) / total
        forearm_mass = total
    return {
        "foot": {"mass": p.foot_mass_kg, "com": (heel + p.foot_length_m / 2, sole + p.foot_thickness_m / 2), "box": foot_box},
        "shank": {"mass": p.shank_mass_kg, "com": (0.0, p.shank_length_m / 2), "seg": ((0.0, 0.0), (0.0, p.shank_length_m))},
        "thigh": {"mass": p.thigh_mass_kg, "com": (0.0, p.thigh_length_m / 2), "seg": ((0.0, 0.0), (0.0, p.thigh_length_m))},
        "torso": {"mass": p.torso_mass_kg, "com": (0.0, p.torso_com_m), "box": torso_box},
        "head": {"mass": p.head_mass_kg, "com": (0.005, 0.02), "box": head_box},
        "upper_arm": {"mass": p.upper_arm_mass_kg, "com": (0.0, -p.upper_arm_length_m / 2), "seg": ((0.0, 0.0), (0.0, -p.upper_arm_length_m))},
        "forearm": {"mass": forearm_mass, "com": (0.0, forearm_com), "seg": ((0.0, 0.0), (0.0, -p.forearm_length_m))},
    }


def center_of_mass(params: DarwinOPParams, posture: Posture, ankle_x_m: float = 0.0) -> np.ndarray:
    """Whole-body centre of mass for a posture with the foot flat, shape (2,), m."""
    fk = forward_kinematics(params, posture, ankle_x_m)
    specs = _body_specs(params)
    total = 0.0
    acc = np.zeros(2)
    for name, (pos, ang) in fk.items():
        m = specs[name]["mass"]
        acc += m * (pos + _rot(specs[name]["com"], ang))
        total += m
    return acc / total


def add_limb(
    space: pymunk.Space,
    position: tuple[float, float],
    angle: float,
    mass_kg: float,
    com: tuple[float, float],
    *,
    segment: tuple[tuple[float, float], tuple[float, float]] | None = None,
    box: list[tuple[float, float]] | None = None,
    radius_m: float = 0.0,
    friction: float = 0.8,
    shape_filter: pymunk.ShapeFilter | None = None,
) -> tuple[pymunk.Body, pymunk.Shape]:
    """Add one rigid link to ``space``: a body and its capsule or box shape.

    Parameters
    ----------
    space : pymunk.Space
    position : (float, float), m
        World position of the body's origin (its joint with the parent).
    angle : float, rad
        World angle of the body.
    mass_kg : float, kg
    com : (float, float), m
        Centre of mass in the body's frame.
    segment : ((float, float), (float, float)), m, optional
        Capsule end points in the body's frame.
    box : list of (float, float), m, optional
        Convex polygon in the body's frame.
    radius_m : float, m
        Capsule radius.
    friction : float
    shape_filter : pymunk.ShapeFilter, optional

    Returns
    -------
    (pymunk.Body, pymunk.Shape)
    """
    if segment is not None:
        a = (segment[0][0] - com[0], segment[0][1] - com[1])
        b = (segment[1][0] - com[0], segment[1][1] - com[1])
        moment = pymunk.moment_for_segment(mass_kg, a, b, max(radius_m, 1e-3))
    elif box is not None:
        moment = pymunk.moment_for_poly(mass_kg, box, (-com[0], -com[1]))
    else:  # pragma: no cover - programming error
        raise ValueError("add_limb needs a segment or a box")
    body = pymunk.Body(mass_kg, moment)
    body.center_of_gravity = com
    body.angle = angle  # before the position: pymunk rotates a body about its centre of mass
    body.position = position
    shape = pymunk.Segment(body, *segment, radius_m) if segment is not None else pymunk.Poly(body, box)
    shape.friction = friction
    shape.elasticity = 0.0
    if shape_filter is not None:
        shape.filter = shape_filter
    space.add(body, shape)
    return body, shape


_ANGLE = pymunk.Body.angle.fget
_SET_RATE = pymunk.SimpleMotor.rate.fset


class _Servo:
    """A pivot joint driven by a proportional position loop with speed and torque limits."""

    def __init__(
        self,
        space: pymunk.Space,
        parent: pymunk.Body,
        child: pymunk.Body,
        anchor_parent: tuple[float, float],
        limits: tuple[float, float],
        params: DarwinOPParams,
        max_torque_nm: float,
    ) -> None:
        self.parent, self.child = parent, child
        self.pivot = pymunk.PivotJoint(parent, child, anchor_parent, (0.0, 0.0))
        self.limit = pymunk.RotaryLimitJoint(parent, child, *limits)
        self.motor = pymunk.SimpleMotor(parent, child, 0.0)
        self.motor.max_force = max_torque_nm
        self.limits = limits
        self.gain = params.servo_gain_per_s
        self.max_speed = params.servo_max_speed_rad_s
        self.target = 0.0
        space.add(self.pivot, self.limit, self.motor)

    @property
    def angle(self) -> float:
        return self.child.angle - self.parent.angle

    def update(self) -> None:
        # pymunk's SimpleMotor drives (w_child - w_parent) to -rate. This runs for every
        # servo at every physics step (about 1.8 million times in a catch experiment), so
        # it calls pymunk's property accessors directly, skipping the attribute hooks of
        # pymunk's typing mixin: the same values, a third of the cost.
        speed = self.gain * (self.target - (_ANGLE(self.child) - _ANGLE(self.parent)))
        speed = max(-self.max_speed, min(self.max_speed, speed))
        _SET_RATE(self.motor, -speed)


class DarwinOP:
    """The articulated pymunk Darwin-OP, placed with its foot flat on the ground.

    Parameters
    ----------
    space : pymunk.Space
        The space to add the robot to (gravity is the space's).
    params : DarwinOPParams
    posture : Posture
        Initial posture; also the initial servo targets.
    ankle_x_m : float, m
        Initial horizontal position of the ankle axis.

    Notes
    -----
    The robot has no clock of its own: whoever steps the space calls `update_servos`
    before each step. Bodies are ``foot, shank, thigh, torso, head, upper_arm, forearm``.
    """

    BODY_NAMES = ("foot", "shank", "thigh", "torso", "head", "upper_arm", "forearm")
    _PARENTS = {
        "ankle": ("foot", "shank", 2),
        "knee": ("shank", "thigh", 2),
        "hip": ("thigh", "torso", 2),
        "neck": ("torso", "head", 1),
        "shoulder": ("torso", "upper_arm", 2),
        "elbow": ("upper_arm", "forearm", 2),
    }

    def __init__(
        self,
        space: pymunk.Space,
        params: DarwinOPParams | None = None,
        posture: Posture = STAND,
        ankle_x_m: float = 0.0,
    ) -> None:
        self.params = params if params is not None else DarwinOPParams()
        self.space = space
        p = self.params
        self.filter = pymunk.ShapeFilter(group=ROBOT_GROUP)
        fk = forward_kinematics(p, posture, ankle_x_m)
        specs = _body_specs(p)
        self.bodies: dict[str, pymunk.Body] = {}
        self.shapes: dict[str, list[pymunk.Shape]] = {}
        for name in self.BODY_NAMES:
            pos, ang = fk[name]
            spec = specs[name]
            radius = p.limb_radius_m if "seg" in spec else 0.0
            body, shape = add_limb(
                space,
                tuple(pos),
                ang,
                spec["mass"],
                spec["com"],
                segment=spec.get("seg"),
                box=spec.get("box"),
                radius_m=radius,
                friction=p.foot_friction if name == "foot" else 0.3,
                shape_filter=self.filter,
            )
            self.bodies[name] = body
            self.shapes[name] = [shape]
        if p.tool_length_m > 0:
            forearm = self.bodies["forearm"]
            tool = pymunk.Segment(
                forearm,
                (0.0, -p.forearm_length_m),
                (0.0, -p.forearm_length_m - p.tool_length_m),
                p.tool_radius_m,
            )
            tool.friction = 0.3
            tool.filter = self.filter
            space.add(tool)
            self.shapes["forearm"].append(tool)
        torso_frame = p.hip_to_torso_frame_m
        anchors = {
            "ankle": (0.0, 0.0),
            "knee": (0.0, p.shank_length_m),
            "hip": (0.0, p.thigh_length_m),
            "neck": (0.0, torso_frame + p.neck_above_torso_frame_m),
            "shoulder": (0.0, torso_frame + p.shoulder_above_torso_frame_m),
            "elbow": (0.0, -p.upper_arm_length_m),
        }
        self.servos: dict[str, _Servo] = {}
        for joint, (parent, child, n) in self._PARENTS.items():
            torque = p.arm_max_torque_nm if joint in ("shoulder", "elbow") else p.servo_max_torque_nm * n
            self.servos[joint] = _Servo(
                space,
                self.bodies[parent],
                self.bodies[child],
                anchors[joint],
                JOINT_LIMITS_RAD[joint],
                p,
                torque,
            )
        self.set_targets(posture)

    # --- servo targets and proprioception -------------------------------------------------
    def set_targets(self, posture: Posture) -> None:
        """Command every servo to the joint angles of ``posture`` (rad), within its limits."""
        for joint, value in zip(JOINTS, posture, strict=True):
            lo, hi = JOINT_LIMITS_RAD[joint]
            self.servos[joint].target = min(hi, max(lo, float(value)))

    @property
    def targets(self) -> Posture:
        """The current servo targets, rad."""
        return Posture(*(self.servos[j].target for j in JOINTS))

    def joint_angles(self) -> Posture:
        """The measured joint angles (encoders), rad."""
        return Posture(*(self.servos[j].angle for j in JOINTS))

    def update_servos(self) -> None:
        """Set each motor's rate from its position error; call before every physics step."""
        for servo in self.servos.values():
            servo.update()

    def camera_position(self) -> np.ndarray:
        """World position of the camera, shape (2,), m."""
        head = self.bodies["head"]
        return np.array(head.local_to_world((self.params.camera_offset_m, 0.0)))

    def head_pitch(self) -> float:
        """World angle of the camera's optical axis above horizontal, rad (IMU + encoders)."""
        return float(self.bodies["head"].angle)

    def toe_x(self) -> float:
        """Horizontal position of the toes (front of the sole), m."""
        foot = self.bodies["foot"]
        return float(foot.local_to_world((self.params.ankle_to_toe_m, -self.params.ankle_height_m)).x)

    def torso_tilt(self) -> float:
        """Torso angle relative to the commanded posture's torso angle with a flat foot, rad."""
        fk = forward_kinematics(self.params, self.targets)
        return float(self.bodies["torso"].angle - fk["torso"][1])

    def center_of_mass(self) -> np.ndarray:
        """Whole-body centre of mass from the simulated bodies, shape (2,), m."""
        acc = np.zeros(2)
        total = 0.0
        for body in self.bodies.values():
            acc += body.mass * np.array(body.local_to_world(body.center_of_gravity))
            total += body.mass
        return acc / total

    def all_shapes(self) -> list[pymunk.Shape]:
        """Every collision shape of the robot."""
        return [s for shapes in self.shapes.values() for s in shapes]

    def is_finite(self) -> bool:
        """True if every body's position, angle and velocity is finite."""
        for b in self.bodies.values():
            vals = (*b.position, b.angle, *b.velocity, b.angular_velocity)
            if not all(math.isfinite(v) for v in vals):
                return False
        return True

    def is_upright(self) -> bool:
        """Cheap health check: finite state, foot flat on the ground, torso where commanded.

        True if every body's state is finite, the foot is tilted by less than 0.1 rad and its
        sole (below the ankle) is less than 1 cm above the ground, and the torso is within
        0.35 rad of the angle its servo targets give with a flat foot. A standing, crouching
        or reaching robot stays far inside these bounds (docs/robot.md); a tipping one
        leaves them within a few tens of milliseconds.
        """
        if not self.is_finite():
            return False
        foot = self.bodies["foot"]
        sole_y = foot.local_to_world((0.0, -self.params.ankle_height_m)).y
        return abs(foot.angle) < 0.1 and sole_y < 0.01 and abs(self.torso_tilt()) < 0.35

    def has_fallen(self) -> bool:
        """True if the robot is not upright (see `is_upright`)."""
        return not self.is_upright()

    # --- kinematic placement ---------------------------------------------------------------
    def place(self, posture: Posture, ankle_x_m: float) -> None:
        """Teleport the robot into ``posture`` with the foot flat at ``ankle_x_m`` (m), at rest.

        Used by `reset`; motion during trials goes through the servos.
        """
        fk = forward_kinematics(self.params, posture, ankle_x_m)
        for name, body in self.bodies.items():
            pos, ang = fk[name]
            body.angle = ang
            body.position = tuple(pos)
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
        self.set_targets(posture)
        self.space.reindex_shapes_for_body(self.bodies["foot"])

    def translate(self, dx_m: float) -> None:
        """Shift the whole robot horizontally by ``dx_m`` (m), keeping its posture."""
        for body in self.bodies.values():
            body.position = (body.position.x + dx_m, body.position.y)
