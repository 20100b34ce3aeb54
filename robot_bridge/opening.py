"""A lintel across the path and a pass under it: body occupancy, the paper's door.

The paper's conclusion names "the possibility to pass through a door depending on its own
body occupancy" as an aspect a separately tuned output neuron could represent. Here the
side-view Darwin-OP meets a lintel, a static bar at height h over the floor ahead, with a
red mark on its lower near edge (paint: the camera sees it, nothing collides with it).

The approach. Walking upright the robot would strike every lintel lower than its head
before it had judged anything, and the mark of such a lintel lies below the standing
camera, where a fixed elevation means nothing. So it creeps up in its lowest posture, the
squat (the body's ``squat``), its camera below every lintel it judges, head pitched up by
`OpeningScene.elevation_deg`, and stops at the first camera frame in which the mark is
at least that high in the image. At a fixed elevation the distance from the squatting
camera to the mark grows with the lintel's height above that camera. Then it takes the
parallax of the mark by its own motion, stand and look, squat and look
(`CatchScene.acquire_parallax`): k = D/E grows with h.

The passes (`OpeningScene.pass_through`): upright (``stand``) or crouched (``pass_crouch``,
knees bent, torso upright), the head level, walking `pass_m` forward. Contact of any of the
robot's shapes with the lintel, found by pymunk's shape query after every few physics
steps, ends the pass as a failure; passing without contact is the success. The squat is a
posture for looking, not one of the passes.

The helmet (`head_extension_m`) is a box on top of the head that adds height; it has no
mass. Ground truth (`true_clearance_m`): the largest lintel height that touches the body in
a pass, found by bisection on throw-away noise-free scenes judged by the physics.

The lintels a body meets (`body_lintel_range_m`) follow from the same physics: from a
centimetre above the squatting body with its taller helmet (`squat_top_m`: no approach
touches) to its highest true clearance and 10% more (upright, the taller helmet: the top of
the read-out's tolerance band), each to the whole centimetre inside. On Darwin-OP2 that is
37 to 55 cm, the range the task was built with.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pymunk

from cx_bodysize.validation import check_number
from robot_bridge import behaviours
from robot_bridge.behaviours import _check_upright
from robot_bridge.darwin import DarwinOP, RobotFellError
from robot_bridge.ground_truth import bisect_boundary
from robot_bridge.kinematics import Posture
from robot_bridge.scene import CatchScene
from robot_bridge.world import GROUND_CATEGORY

__all__ = [
    "LINTEL_FOOT_M",
    "LINTEL_HEADROOM",
    "PASSES",
    "WORLD_TOP_M",
    "OpeningScene",
    "OpeningWorld",
    "body_lintel_range_m",
    "squat_top_m",
    "true_clearance_m",
]

#: The passes, in order of cost (the options of the task), and the body's postures they
#: walk in (`kinematics.Postures`): upright, or the crouched pass (knees bent, torso
#: upright, head level). The robot creeps and looks in its ``squat``.
PASSES = {"upright": "stand", "crouched": "pass_crouch"}
#: The world's top: no lintel above it (m).
WORLD_TOP_M = 2.0
#: The lowest lintel of a body's range is this far above its squat with the taller helmet (m).
LINTEL_FOOT_M = 0.01
#: The highest is its highest true clearance and this fraction more.
LINTEL_HEADROOM = 0.10


class OpeningWorld:
    """The floor, the lintel (a static box) and the mark on its lower near edge.

    It offers the interface of `robot_bridge.world.World` that `CatchScene` uses, the mark
    standing in for the ball.

    Parameters
    ----------
    space : pymunk.Space
    near_x_m : float, m
        The lintel's near face.
    height_m : float, m, in (0, WORLD_TOP_M)
        Its lower edge above the floor.
    depth_m, thickness_m : float, m
        Its extent along the path and upwards.
    mark_radius_m : float, m
        Radius of the red mark, centred on the lower near edge.
    """

    def __init__(
        self,
        space,
        near_x_m: float,
        height_m: float,
        *,
        depth_m: float = 0.04,
        thickness_m: float = 0.05,
        mark_radius_m: float = 0.012,
    ):
        self.space, self.radius_m = space, float(mark_radius_m)
        ground = pymunk.Poly(space.static_body, [(-50, -1), (50, -1), (50, 0), (-50, 0)])
        ground.friction, ground.filter = 1.0, pymunk.ShapeFilter(categories=GROUND_CATEGORY)
        x0, y0 = float(near_x_m), float(height_m)
        box = [
            (x0, y0),
            (x0 + depth_m, y0),
            (x0 + depth_m, y0 + thickness_m),
            (x0, y0 + thickness_m),
        ]
        self.lintel = pymunk.Poly(space.static_body, box)
        self.lintel.friction = 0.3
        space.add(ground, self.lintel)
        self.ball = pymunk.Body(body_type=pymunk.Body.STATIC)  # the mark's pose, no shape
        self.ball.position = (x0, y0)
        self.near_x_m, self.height_m = x0, y0

    def ball_position(self) -> np.ndarray:
        """The mark's centre, shape (2,), m."""
        return np.array(self.ball.position, dtype=float)

    def floor_spans(self) -> list[tuple[float, float]]:
        """One floor under everything (`robot_bridge.viz` draws it)."""
        return [(self.near_x_m - 2.0, self.near_x_m + 2.0)]

    def damp_ball(self, dt_s: float) -> None:
        """The mark does not move over ``dt_s`` (s)."""

    def rolling(self, dt_s: float) -> None:
        """Nothing rolls over ``dt_s`` (s), for the compiled stepper."""
        return None


class OpeningScene(CatchScene):
    """A Darwin-OP before a lintel, the camera, the approach, the parallax and the passes.

    Parameters
    ----------
    lintel_height_m : float, m, in (0, WORLD_TOP_M)
        The lintel's lower edge above the floor.
    seed : int, numpy.random.SeedSequence or None
        Seeds the camera noise as in `CatchScene`.
    start_m : float, m, in [0.1, 2]
        The lintel's near face ahead of the toes at the start of an approach.
    head_extension_m : float, m, in [0, 0.3]
        Height of the helmet on the head (0: none).
    elevation_deg : float, deg, in (5, 40)
        The mark's elevation in the squatting camera's image at which the approach stops.
    centroid_noise_px : float, px
        Camera noise on the mark's image centre, as in `CatchScene`.
    dt_s : float, s
        The physics step, as in `CatchScene`.
    frames_per_look, params, camera_params, behaviour
        As in `CatchScene` (no tool, no step noise).
    pass_m : float, m, > 0
        How far a pass walks.
    """

    def __init__(
        self,
        lintel_height_m: float = 0.45,
        seed=None,
        *,
        start_m: float = 0.9,
        head_extension_m: float = 0.0,
        elevation_deg: float = 20.0,
        centroid_noise_px: float = 0.0,
        frames_per_look: int = 4,
        dt_s: float = 1.0 / 500.0,
        params=None,
        camera_params=None,
        behaviour=None,
        pass_m: float = 1.1,
        body=None,
    ) -> None:
        self.lintel_height_m = _check_height(lintel_height_m)
        self.start_m = check_number("OpeningScene", "start_m", start_m, ge=0.1, le=2.0)
        self.head_extension_m = _check_helmet(head_extension_m)
        self.elevation_deg = check_number(
            "OpeningScene", "elevation_deg", elevation_deg, gt=5, lt=40
        )
        self.pass_m = check_number("OpeningScene", "pass_m", pass_m, gt=0, le=5)
        super().__init__(
            0.0,
            0.1,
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

    def _check_ball_distance(self, d: float) -> float:
        return float(d)

    def _build_body_and_world(self) -> None:
        """The robot standing at x = 0 with its helmet, the lintel ``start_m`` ahead."""
        self.robot = DarwinOP(self.space, self.params, None, 0.0)
        if self.head_extension_m > 0:
            back, front, _, top = self.params.head_box_m  # on top of the head's box
            e = self.head_extension_m
            box = [(back, top), (front, top), (front, top + e), (back, top + e)]
            helmet = pymunk.Poly(self.robot.bodies["head"], box)  # no mass of its own
            helmet.filter = self.robot.filter
            self.space.add(helmet)
            self.robot.shapes["head"].append(helmet)
        self.world = OpeningWorld(
            self.space, self.robot.toe_x() + self.start_m, self.lintel_height_m
        )

    def set_lintel(self, height_m: float, start_m: float | None = None) -> None:
        """A new lintel (and start distance), the robot put back standing at the start; the
        camera's random stream goes on."""
        self.lintel_height_m = _check_height(height_m)
        if start_m is not None:
            self.start_m = check_number("OpeningScene", "start_m", start_m, ge=0.1, le=2.0)
        self._build_space()
        self.last_acquisition = None
        self.step(int(round(0.2 / self.dt_s)))

    def set_helmet(self, head_extension_m: float) -> None:
        """Put on (or take off) the helmet, ``head_extension_m`` (m) high; takes effect with
        the next `set_lintel`."""
        self.head_extension_m = _check_helmet(head_extension_m)

    # --- motions -----------------------------------------------------------------------------
    def stand(self) -> None:
        """Stand up, keeping the head's pitch in the world (the mark stays in view)."""
        self._posture(self.params.posture("stand"), math.degrees(self.robot.head_pitch()), "stand")

    def crouch(self) -> None:
        """The parallax crouch is the squat, the head pitched up by `elevation_deg`, where
        the approach left the mark."""
        self._posture(self.params.posture("squat"), self.elevation_deg, "crouch")

    def _posture(self, posture: Posture, pitch_deg: float, name: str) -> None:
        """Move into ``posture`` with the head at ``pitch_deg`` (deg) above horizontal."""
        torso = posture.ankle + posture.knee + posture.hip
        behaviours._check_upright(self, name)
        target = posture._replace(neck=math.radians(pitch_deg) - torso)
        b = self.behaviour
        behaviours.move_to(self, target, b.posture_time_s, b.settle_s)
        self.robot.posture_name = name

    def touching(self) -> bool:
        """Whether any of the robot's shapes touches the lintel (pymunk's shape query)."""
        mine = set(self.robot.all_shapes())
        return any(q.shape in mine for q in self.space.shape_query(self.world.lintel))

    def approach(self, steps: int | None = None) -> float:
        """Creep up in the squat until the mark is `elevation_deg` up in the image; the
        distance walked (m). Stops too when the mark is lost or after ``start_m``."""
        self._posture(self.params.posture("squat"), self.elevation_deg, "crouch")
        b, walked = self.behaviour, 0.0
        frame = max(1, int(round(1.0 / 30.0 / self.dt_s)))  # the camera's 30 fps
        dx = b.step_length_m / b.step_duration_s * self.dt_s
        target = math.radians(self.elevation_deg)
        while walked < self.start_m:
            d = self.detect()
            if not d.visible or d.elevation_rad >= target:
                break
            self.walk_steps(frame, dx)
            walked += frame * dx
        _check_upright(self, "approach")
        return walked

    def pass_through(self, option: str) -> bool:
        """Walk `pass_m` forward upright or crouched (`PASSES`), head level; True if no part
        of the body touched the lintel. The robot ends where it stopped."""
        try:
            self._posture(self.params.posture(PASSES[option]), 0.0, option)
            if self.touching():
                return False
            b = self.behaviour
            chunk = max(1, int(round(0.005 / (b.step_length_m / b.step_duration_s) / self.dt_s)))
            dx = b.step_length_m / b.step_duration_s * self.dt_s
            for _ in range(int(math.ceil(self.pass_m / (chunk * dx)))):
                self.walk_steps(chunk, dx)
                if self.touching():
                    return False
            _check_upright(self, option)
        except RobotFellError:
            return False
        return True


def _check_height(h: float) -> float:
    h = check_number("OpeningScene", "lintel_height_m", h)
    if not 0 < h < WORLD_TOP_M:
        raise ValueError(
            f"OpeningScene.lintel_height_m must be above the floor (0 m) and below the world's "
            f"top ({WORLD_TOP_M} m), got {h!r}"
        )
    return h


def _check_helmet(e: float) -> float:
    return check_number("OpeningScene", "head_extension_m", e, ge=0, le=0.3)


def _touches(params, behaviour, helmet: float, dt_s: float, option: str, h: float) -> bool:
    scene = OpeningScene(
        h, 0, start_m=0.15, head_extension_m=helmet, dt_s=dt_s, params=params, behaviour=behaviour
    )
    scene.crouch()  # where a pass starts from: the squat after the parallax
    scene.pass_m = 0.45
    return not scene.pass_through(option)


@functools.lru_cache(maxsize=32)
def _true_clearance(params, behaviour, helmet: float, dt_s: float, option: str) -> float:
    return bisect_boundary(lambda h: _touches(params, behaviour, helmet, dt_s, option, h), 0.1, 0.9)


def true_clearance_m(scene: OpeningScene, option: str) -> float:
    """The largest lintel height (m) that touches the body in the ``option`` pass
    (``"upright"`` or ``"crouched"``), found by bisection (0.5 mm) on throw-away
    noise-free scenes with the scene's body and helmet, judged by the physics. For
    evaluation only: never fed to learning."""
    if option not in PASSES:
        raise ValueError(f"option must be one of {list(PASSES)}, got {option!r}")
    return _true_clearance(
        scene.params, scene.behaviour, scene.head_extension_m, scene.dt_s, option
    )


@functools.lru_cache(maxsize=32)
def _squat_top(params, behaviour, helmet: float, dt_s: float) -> float:
    scene = OpeningScene(
        1.5, 0, head_extension_m=helmet, dt_s=dt_s, params=params, behaviour=behaviour
    )
    scene.crouch()  # the approach's squat, settled in the physics, the lintel far off
    return max(shape.bb.top for shape in scene.robot.all_shapes())


def squat_top_m(body=None, head_extension_m: float = 0.0) -> float:
    """The highest point (m) of the body's shapes, its helmet ``head_extension_m`` (m) on,
    in the approach's squat, settled in the physics (a noise-free scene, the lintel far
    ahead): the lowest lintel the squatting robot could creep under. For evaluation and
    for the task's range only: never fed to learning."""
    scene = OpeningScene(1.5, 0, head_extension_m=head_extension_m, body=body)
    return _squat_top(scene.params, scene.behaviour, scene.head_extension_m, scene.dt_s)


@functools.lru_cache(maxsize=32)
def _lintel_range(body, helmets: tuple[float, ...]) -> tuple[float, float]:
    top = max(squat_top_m(body, e) for e in helmets)
    scenes = [OpeningScene(1.5, 0, head_extension_m=e, body=body) for e in helmets]
    clear = max(true_clearance_m(s, "upright") for s in scenes)
    lo = math.ceil(100 * (top + LINTEL_FOOT_M) - 1e-6) / 100
    hi = math.floor(100 * clear * (1 + LINTEL_HEADROOM) + 1e-6) / 100
    return lo, hi


def body_lintel_range_m(body=None, helmets=(0.0,)) -> tuple[float, float]:
    """The lintel heights (m) a body meets, with any of ``helmets`` (m) on: from
    `LINTEL_FOOT_M` above its squat with the tallest of them (`squat_top_m`), to the
    centimetre above, to its highest true clearance (upright, the tallest helmet:
    `true_clearance_m`) and `LINTEL_HEADROOM` more, to the centimetre below. Darwin-OP2
    with no helmet or the 6 cm one: (0.37, 0.55)."""
    from robot_bridge.bodies import load_body

    helmets = tuple(sorted({_check_helmet(e) for e in helmets}))
    if not helmets:
        raise ValueError("body_lintel_range_m needs at least one helmet height, got none")
    return _lintel_range(load_body(body) if body is not None else load_body(), helmets)
