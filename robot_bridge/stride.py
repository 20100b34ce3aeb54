"""A gap in the floor and a stride across it: the humanoid version of the fly's gap climbing.

The paper's conclusion names "the possibility to pass through a door depending on its own
body occupancy" as an aspect a second output neuron could represent; the fly experiment that
motivates the model is gap crossing (Pick and Strauss 2005). Here the side-view Darwin-OP
stands at the near edge of a gap of width W in the floor, takes the parallax of a red mark
on the far edge (stand, crouch: the catch experiment's `acquire_parallax`), and, if its
"passable" neuron fires, strides across.

The body. The catch model lumps both legs into one (in the side view they coincide). For a
stride the legs must part, so `StridingDarwinOP` splits the lumped leg into a stance leg and
a swing leg, each with one side's masses and one side's servos: the swing leg is a
``swing_thigh -> swing_shank -> swing_foot`` chain hanging from the torso at the hip. Both
legs follow the same posture (`set_targets`), so standing is the catch robot's; only
`stride` moves the swing leg alone. The gap's crouch (the body's ``gap_crouch``) keeps the torso
upright, so that the camera moves down and a little back and no mark ahead lies on the
line of its displacement (where parallax vanishes).

The stride (`stride`) starts from the crouch and is a motor program of the swing leg by
inverse kinematics of its two links, with the foot kept flat: lift the foot
(`StrideParams.lift_m`), carry it forward to the farthest point the leg reaches at floor
level from the crouch's hip height, lower it to `StrideParams.press_m` below floor
level, and test the load: the swing servos keep `StrideParams.load_torque_fraction` of
their torque, so that the leg rests its weight on whatever is under the foot. Over the far
floor the foot stays there; over the gap, or with too little of the sole on the edge, it
drops. The physics alone decides which happens, and the robot tells it from
proprioception: the swing foot's sole ended within `StrideParams.landed_m` of the floor's
height, flat, and the stance robot stayed upright. A foot in the gap ends the trial (the
robot is put back; nothing raises).

The world (`GapWorld`): two static floor blocks, the near one ending at the near edge and
the far one starting W beyond it, and a red disc (the mark) resting on the far floor at its
edge. The mark has no collision shape: it is paint, seen by the camera only. The camera
draws only the mark, as it draws only the ball in the catch scene (`robot_bridge.camera`),
so the brain's only input about the gap is the mark's parallax.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pymunk

from cx_bodysize.validation import Validated, check_number, param
from robot_bridge import behaviours
from robot_bridge.behaviours import _check_upright, _steps, motor_program
from robot_bridge.darwin import DarwinOP, RobotFellError, _Servo, add_limb
from robot_bridge.ground_truth import bisect_boundary
from robot_bridge.kinematics import Posture, body_specs, forward_kinematics
from robot_bridge.scene import CatchScene
from robot_bridge.world import GROUND_CATEGORY

__all__ = [
    "GapScene",
    "GapWorld",
    "MarkParams",
    "StrideParams",
    "StridingDarwinOP",
    "stride",
    "true_stride_m",
]

#: The swing leg's joints, in the order of `StridingDarwinOP.swing_targets`.
SWING_JOINTS = ("swing_hip", "swing_knee", "swing_ankle")


@dataclass(frozen=True)
class StrideParams(Validated):
    """The stride motor program.

    Parameters
    ----------
    lift_m : float, m, > 0
        Height of the swing foot's sole above the floor while it is carried forward.
    press_m : float, m, > 0
        How far below floor level the program aims the sole when it lowers the foot: the
        floor stops it there, a gap does not.
    reach_fraction : float, in (0, 1)
        The swing leg's hip-to-ankle distance at the far point, as a fraction of its
        straight length (a fully straight knee is a singular pose for the servos).
    lift_s, swing_s, lower_s, hold_s : float, s, > 0
        Durations of lifting the foot, carrying it forward, lowering it, and of the load
        test before the outcome is judged.
    load_torque_fraction : float, in (0, 1)
        During the load test the swing leg's servos keep this fraction of their torque:
        the leg rests its weight on whatever is under the foot, and over the gap it drops.
    landed_m : float, m, > 0
        The foot has landed if its sole ends within this height of the floor.
    """

    lift_m: float = param(0.03, gt=0)  # m
    press_m: float = param(0.005, gt=0)  # m
    reach_fraction: float = param(0.97, gt=0, lt=1)
    lift_s: float = param(0.3, gt=0)  # s
    swing_s: float = param(0.6, gt=0)  # s
    lower_s: float = param(0.4, gt=0)  # s
    hold_s: float = param(0.4, gt=0)  # s
    load_torque_fraction: float = param(0.05, gt=0, lt=1)
    landed_m: float = param(0.006, gt=0)  # m


@dataclass(frozen=True)
class MarkParams(Validated):
    """The red mark on the far edge of the gap.

    Parameters
    ----------
    radius_m : float, m, > 0
        Radius of the red disc, which stands at the far edge (its near side at the edge).
    height_m : float, m, >= 0
        Height of the disc's centre above the floor; 0 for the radius (a disc resting on
        the floor).
    """

    radius_m: float = param(0.035, gt=0)  # m
    height_m: float = param(0.0, ge=0)  # m


class GapWorld:
    """Two floor blocks with a gap of ``gap_m`` between them, and the mark on the far edge.

    It offers the interface of `robot_bridge.world.World` that `CatchScene` uses (``ball``,
    ``ball_position``, ``radius_m``, ``damp_ball``, ``place_ball``), the mark standing in
    for the ball.

    Parameters
    ----------
    space : pymunk.Space
    edge_x_m : float, m
        The near edge.
    gap_m : float, m, >= 0
        Width of the gap.
    params : MarkParams, optional
    friction : float
        Floor friction.
    """

    def __init__(
        self,
        space: pymunk.Space,
        edge_x_m: float,
        gap_m: float,
        params: MarkParams | None = None,
        friction: float = 1.0,
    ) -> None:
        self.space = space
        self.params = params if params is not None else MarkParams()
        self.friction = float(friction)
        self.edge_x_m = float(edge_x_m)
        self.ball = pymunk.Body(body_type=pymunk.Body.STATIC)  # the mark's pose, no shape
        self._floors: list[pymunk.Shape] = []
        self.set_gap(gap_m)

    @property
    def radius_m(self) -> float:
        """The mark's radius, m."""
        return self.params.radius_m

    @property
    def far_edge_x_m(self) -> float:
        """The far edge, m."""
        return self.edge_x_m + self.gap_m

    def set_gap(self, gap_m: float) -> None:
        """Rebuild the floor with a gap of ``gap_m`` (m) beyond the near edge."""
        gap_m = check_number("GapWorld", "gap_m", gap_m, ge=0, le=1.0)
        self.gap_m = float(gap_m)
        if self._floors:
            self.space.remove(*self._floors)
        near, far = self.edge_x_m, self.edge_x_m + self.gap_m
        self._floors = []
        for x0, x1 in ((-50.0, near), (far, 50.0)):
            block = pymunk.Poly(
                self.space.static_body, [(x0, -1.0), (x1, -1.0), (x1, 0.0), (x0, 0.0)]
            )
            block.friction = self.friction
            block.elasticity = 0.0
            block.filter = pymunk.ShapeFilter(categories=GROUND_CATEGORY)
            self._floors.append(block)
        self.space.add(*self._floors)
        height = self.params.height_m or self.params.radius_m
        self.ball.position = (far + self.params.radius_m, height)

    def floor_spans(self) -> list[tuple[float, float]]:
        """The floor blocks' extents (x0, x1), m, near then far (`robot_bridge.viz` draws them)."""
        return [(self.edge_x_m - 1.0, self.edge_x_m), (self.far_edge_x_m, self.far_edge_x_m + 1.0)]

    def place_ball(self, x_m: float) -> None:  # the CatchScene interface
        """Move the far edge so that the mark's centre is at ``x_m`` (m)."""
        self.set_gap(float(x_m) - self.params.radius_m - self.edge_x_m)

    def ball_position(self) -> np.ndarray:
        """The mark's centre, shape (2,), m."""
        return np.array(self.ball.position, dtype=float)

    def damp_ball(self, dt_s: float) -> None:
        """The mark does not move: nothing to damp over the step ``dt_s`` (s)."""

    def rolling(self, dt_s: float) -> None:
        """Nothing rolls over a step of ``dt_s`` (s), for the compiled stepper
        (`robot_bridge.stepper`)."""
        return None


class StridingDarwinOP(DarwinOP):
    """The side-view Darwin-OP with its legs parted: a stance leg and a swing leg.

    The lumped leg of `DarwinOP` (``foot``, ``shank``, ``thigh``) becomes the stance leg,
    with half the masses and half the servo torque (one side's); the swing leg
    (``swing_thigh``, ``swing_shank``, ``swing_foot``) hangs from the hip with the other
    half. `set_targets` moves both legs alike, so a posture means what it means for
    `DarwinOP`; `set_swing_targets` moves the swing leg alone.
    """

    def __init__(self, space, params=None, posture=None, ankle_x_m: float = 0.0) -> None:
        self._swing_free = False
        super().__init__(space, params, posture, ankle_x_m)
        p = self.params
        posture = p.posture("stand") if posture is None else posture
        for name in ("foot", "shank", "thigh"):
            body = self.bodies[name]
            body.mass, body.moment = body.mass / 2, body.moment / 2
        for joint in ("ankle", "knee", "hip"):
            self.servos[joint].motor.max_force /= 2
        specs = body_specs(p)
        fk = forward_kinematics(p, posture, ankle_x_m)
        swing_specs = {
            "swing_thigh": (
                fk["torso"][0],
                fk["thigh"][1],
                specs["thigh"]["mass"] / 2,
                (0.0, -p.thigh_length_m / 2),
                {"segment": ((0.0, 0.0), (0.0, -p.thigh_length_m))},
            ),
            "swing_shank": (
                fk["thigh"][0],
                fk["shank"][1],
                specs["shank"]["mass"] / 2,
                (0.0, -p.shank_length_m / 2),
                {"segment": ((0.0, 0.0), (0.0, -p.shank_length_m))},
            ),
            "swing_foot": (
                fk["foot"][0],
                0.0,
                specs["foot"]["mass"] / 2,
                specs["foot"]["com"],
                {"box": specs["foot"]["box"]},
            ),
        }
        for name, (pos, ang, mass, com, shape) in swing_specs.items():
            body, sh = add_limb(
                space,
                tuple(pos),
                ang,
                mass,
                com,
                radius_m=p.limb_radius_m if "segment" in shape else 0.0,
                friction=p.foot_friction if name == "swing_foot" else 0.3,
                shape_filter=self.filter,
                **shape,
            )
            self.bodies[name] = body
            self.shapes[name] = [sh]
        # A swing joint's angle is the stance joint's, negated: the chain runs the other way.
        chain = {
            "swing_hip": ("torso", "swing_thigh", (0.0, 0.0), "hip"),
            "swing_knee": ("swing_thigh", "swing_shank", (0.0, -p.thigh_length_m), "knee"),
            "swing_ankle": ("swing_shank", "swing_foot", (0.0, -p.shank_length_m), "ankle"),
        }
        for joint, (parent, child, anchor, mirror) in chain.items():
            lo, hi = getattr(p.limits, mirror)
            self.servos[joint] = _Servo(
                space,
                self.bodies[parent],
                self.bodies[child],
                anchor,
                (-hi, -lo),
                p,
                p.servo_max_torque_nm,
            )
        self.set_targets(posture)

    def set_targets(self, posture) -> None:
        """Command the posture to both legs (the swing leg mirrored), the torso, head and arm."""
        super().set_targets(posture)
        if "swing_hip" in self.servos and not self._swing_free:
            t = super().targets
            self.set_swing_targets(-t.hip, -t.knee, -t.ankle)

    def set_swing_targets(self, hip: float, knee: float, ankle: float) -> None:
        """Command the swing leg's joints (rad, child minus parent along torso -> foot)."""
        for joint, value in zip(SWING_JOINTS, (hip, knee, ankle), strict=True):
            lo, hi = self.servos[joint].limits
            self.servos[joint].target = min(hi, max(lo, float(value)))

    @property
    def swing_targets(self) -> tuple[float, float, float]:
        """The swing leg's servo targets, rad."""
        return tuple(self.servos[j].target for j in SWING_JOINTS)

    def swing_sole_y(self) -> float:
        """Height of the swing foot's sole above the floor level, m (lowest sole corner)."""
        foot = self.bodies["swing_foot"]
        p = self.params
        heel = p.ankle_to_toe_m - p.foot_length_m
        return float(
            min(foot.local_to_world((x, -p.ankle_height_m)).y for x in (heel, p.ankle_to_toe_m))
        )

    def swing_toe_x(self) -> float:
        """Horizontal position of the swing foot's toes, m."""
        p = self.params
        foot = self.bodies["swing_foot"]
        return float(foot.local_to_world((p.ankle_to_toe_m, -p.ankle_height_m)).x)

    def place(self, posture, ankle_x_m: float) -> None:
        """As `DarwinOP.place` (the ankle at ``ankle_x_m``, m), with the swing leg beside the
        stance leg."""
        super().place(posture, ankle_x_m)
        fk = forward_kinematics(self.params, posture, ankle_x_m)
        poses = {
            "swing_thigh": (fk["torso"][0], fk["thigh"][1]),
            "swing_shank": (fk["thigh"][0], fk["shank"][1]),
            "swing_foot": (fk["foot"][0], 0.0),
        }
        for name, (pos, ang) in poses.items():
            body = self.bodies[name]
            body.angle = ang
            body.position = tuple(pos)
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
        self._swing_free = False
        self.set_targets(posture)


def _leg_ik(l1: float, l2: float, dx: float, dy: float) -> tuple[float, float]:
    """World angles (thigh, shank) of a two-link leg hanging from the hip whose ankle is at
    (dx, dy) from it (dy < 0), knee forward. A body's angle rotates its hanging -y axis."""
    r = math.hypot(dx, dy)
    r = min(r, 0.9999 * (l1 + l2))
    phi = math.atan2(dx, -dy)
    cos_g = (l1 * l1 + r * r - l2 * l2) / (2 * l1 * r)
    g1 = math.acos(max(-1.0, min(1.0, cos_g)))
    cos_g2 = (l2 * l2 + r * r - l1 * l1) / (2 * l2 * r)
    g2 = math.acos(max(-1.0, min(1.0, cos_g2)))
    return phi + g1, phi - g2


def _swing_to(scene, start, end, duration_s: float) -> None:
    """Move the swing ankle along a straight line from ``start`` to ``end`` (m, relative to
    the hip's crouch position), foot flat, with a smoothstep in time."""
    robot = scene.robot
    p = robot.params
    torso = float(robot.bodies["torso"].angle)
    n = _steps(scene, duration_s)
    with motor_program(scene) as step:
        for i in range(1, n + 1):
            s = i / n
            s = s * s * (3.0 - 2.0 * s)
            dx = start[0] + (end[0] - start[0]) * s
            dy = start[1] + (end[1] - start[1]) * s
            th1, th2 = _leg_ik(p.thigh_length_m, p.shank_length_m, dx, dy)
            robot.set_swing_targets(th1 - torso, th2 - th1, -th2)
            step()


def stride(scene: GapScene) -> bool:
    """The stride motor program, from the crouch: lift, carry forward, lower, hold.

    Returns whether the swing foot landed (proprioception: its sole within
    `StrideParams.landed_m` of floor level and flat) with the robot upright. A foot in the
    gap returns False and leaves the robot as it is; `GapScene.reset_pose` puts it back.
    """
    robot = scene.robot
    p = robot.params
    s = scene.stride_params
    _check_upright(scene, "stride")
    if robot.posture_name != "crouch":
        scene.crouch()
    fk = forward_kinematics(p, robot.targets, float(robot.bodies["foot"].position.x))
    hip = fk["torso"][0]
    floor_dy = p.ankle_height_m - float(hip[1])  # ankle at floor level, relative to the hip
    start_dx = float(fk["foot"][0][0] - hip[0])
    legs = p.thigh_length_m + p.shank_length_m
    lifted_dy = floor_dy + s.lift_m
    far_dx = math.sqrt(max(0.0, (s.reach_fraction * legs) ** 2 - floor_dy**2))
    robot._swing_free = True
    _swing_to(scene, (start_dx, floor_dy), (start_dx, lifted_dy), s.lift_s)
    _swing_to(scene, (start_dx, lifted_dy), (far_dx, lifted_dy), s.swing_s)
    _swing_to(scene, (far_dx, lifted_dy), (far_dx, floor_dy - s.press_m), s.lower_s)
    motors = [robot.servos[j].motor for j in SWING_JOINTS]
    full = [m.max_force for m in motors]
    for m in motors:
        m.max_force *= s.load_torque_fraction
    scene.step(_steps(scene, s.hold_s))
    for m, f in zip(motors, full, strict=True):
        m.max_force = f
    foot = robot.bodies["swing_foot"]
    landed = (
        abs(robot.swing_sole_y()) < s.landed_m
        and abs(float(foot.angle)) < 0.15
        and robot.is_upright()
    )
    return bool(landed)


class GapScene(CatchScene):
    """A Darwin-OP at the near edge of a gap, a red mark on the far edge, the camera.

    Parameters
    ----------
    gap_m : float, m, >= 0
        Width of the gap.
    seed : int, numpy.random.SeedSequence or None
        Seeds the camera noise (and the unused step noise) as in `CatchScene`.
    edge_margin_m : float, m, >= 0
        The near edge's distance ahead of the stance foot's toes.
    centroid_noise_px : float, px, >= 0
        Gaussian noise on the detected mark's centre row.
    frames_per_look : int, >= 1
        Camera frames averaged for each elevation.
    dt_s : float, s, > 0
        Fixed physics step.
    params, camera_params, behaviour
        As in `CatchScene` (no tool: the tool is for reaching).
    mark : MarkParams, optional
    stride_params : StrideParams, optional
    """

    def __init__(
        self,
        gap_m: float = 0.05,
        seed=None,
        *,
        edge_margin_m: float = 0.0,
        centroid_noise_px: float = 0.0,
        frames_per_look: int = 4,
        dt_s: float = 1.0 / 500.0,
        params=None,
        camera_params=None,
        behaviour=None,
        mark: MarkParams | None = None,
        stride_params: StrideParams | None = None,
        body=None,
    ) -> None:
        self.mark = mark if mark is not None else MarkParams()
        self.stride_params = stride_params if stride_params is not None else StrideParams()
        self.gap_m = check_number("GapScene", "gap_m", gap_m, ge=0, le=1.0)
        self.edge_margin_m = check_number("GapScene", "edge_margin_m", edge_margin_m, ge=0, le=0.2)
        super().__init__(
            0.0,
            self.mark.radius_m,
            seed,
            centroid_noise_px=centroid_noise_px,
            step_noise=0.0,
            frames_per_look=frames_per_look,
            dt_s=dt_s,
            params=params,
            camera_params=camera_params,
            behaviour=behaviour,
            body=body,
        )

    @property
    def crouch_posture(self) -> Posture:
        """The gap's parallax crouch: the body's ``gap_crouch``. Darwin-OP2's is the legs of
        the catch's crouch with the torso upright, so that the camera moves down and a
        little back (with the catch's crouch the forward lean moves the camera forward too,
        and a floor mark about 16 cm ahead of the toes lies on the line of the camera's
        displacement: no parallax at all there)."""
        return self.params.posture("gap_crouch")

    def _check_ball_distance(self, d: float) -> float:
        return check_number("GapScene", "mark distance", d, ge=0)

    def _build_body_and_world(self) -> None:
        """The two-legged robot standing at x = 0, the near edge ``edge_margin_m`` ahead of
        its toes, the gap and the mark."""
        self.robot = StridingDarwinOP(self.space, self.params, None, 0.0)
        self.world = GapWorld(
            self.space, self.robot.toe_x() + self.edge_margin_m, self.gap_m, self.mark
        )

    def set_gap(self, gap_m: float, edge_margin_m: float | None = None) -> None:
        """A new gap (and near-edge margin), with the robot put back standing at the edge.

        The camera's random stream goes on (a new trial, not a replay)."""
        gap_m = check_number("GapScene", "gap_m", gap_m, ge=0, le=1.0)
        if edge_margin_m is not None:
            self.edge_margin_m = check_number(
                "GapScene", "edge_margin_m", edge_margin_m, ge=0, le=0.2
            )
        self.gap_m = float(gap_m)
        self.reset_pose()

    def reset_pose(self) -> None:
        """Put the robot back standing at the near edge (after a foot in the gap, say); the
        random streams go on."""
        self._build_space()
        self.last_acquisition = None
        self.step(int(round(0.2 / self.dt_s)))

    @property
    def mark_distance_m(self) -> float:
        """Horizontal distance from the stance toes to the mark's centre, m (ground truth)."""
        return float(self.world.ball.position.x) - self.robot.toe_x()

    def crouch(self) -> None:
        """Crouch straight down (`GapScene.crouch_posture`), keeping the head's tilt."""
        behaviours._change_posture(self, self.crouch_posture, "crouch")

    def attempt_stride(self) -> bool:
        """Stride across; True if the foot landed on the far side (see `stride`)."""
        return stride(self)


def _crosses(params, behaviour, stride_params, mark, dt_s: float, gap_m: float) -> bool:
    scene = GapScene(
        gap_m,
        0,
        dt_s=dt_s,
        params=params,
        behaviour=behaviour,
        mark=mark,
        stride_params=stride_params,
    )
    scene.crouch()
    try:
        return stride(scene)
    except RobotFellError:
        return False


@functools.lru_cache(maxsize=16)
def _true_stride(params, behaviour, stride_params, mark, dt_s: float) -> float:
    return bisect_boundary(
        lambda w: _crosses(params, behaviour, stride_params, mark, dt_s, w), 0.0, 0.4
    )


def true_stride_m(scene: GapScene) -> float:
    """The widest gap (m) the stride crosses from the edge, found by bisection (0.5 mm) on
    throw-away noise-free scenes judged by the physics. For evaluation only."""
    return _true_stride(scene.params, scene.behaviour, scene.stride_params, scene.mark, scene.dt_s)
