"""Hello Robot Stretch before a lintel, in the side view: the mast height is its occupancy.

The opening (`robot_bridge.opening`) for a ``mobile_manipulator``. Stretch cannot lower
itself: its lift moves the arm up and down the mast, not the head on top of it, so it has
one pass, upright (a drive under the lintel), and only the upright neuron
(`robot_bridge.tasks.opening.OpeningConfig.passes`).

The side view (x forward from the drive wheels' axis, z up) is the base, the mast, the lift
with the stowed arm, and the head with its pan-tilt camera; the helmet
(`head_extension_m`) is a box on top of the head. Every part is a shape of one
position-controlled (kinematic) pymunk body, as `robot_bridge.mobile.DriveByScene`'s arm is;
contact of any of them with the lintel, found by pymunk's shape query, is the failure.
The figures are the body's ``[side_view]`` (`robot_bridge.drive.MobileParams`' ``side_*``
fields; Stretch's, in ``hello_robot_stretch.toml``, are MuJoCo Menagerie's
``hello_robot_stretch/stretch.xml`` body tree: link_mast, link_head, link_head_pan,
link_head_tilt, realsense, camera_rgb, link_lift; the shapes' extents around those frames,
the meshes not read, are this model's choices, in the file's comments). A body without a
side view is refused by the opening in one line.

The approach drives towards the lintel, the head tilted up by `elevation_deg`, and stops at
the first camera frame in which the mark is at least that high in the image. The parallax
is the base's own motion along the direction of travel: back up by the baseline E
(`BASELINE_M`), look, drive E forward, look; the two elevation angles of the mark, from
that direction, go to the PB (k = D/E grows with the lintel's height above the camera).
The brain is given no height.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pymunk

from cx_bodysize.geometry import parallax_ratio
from cx_bodysize.pb import ParallaxParams
from cx_bodysize.validation import check_int, check_number
from robot_bridge.bodies import load_body
from robot_bridge.camera import PinholeCamera
from robot_bridge.drive import SIDE_BOXES
from robot_bridge.ground_truth import bisect_boundary
from robot_bridge.opening import (
    LINTEL_HEADROOM,
    OpeningWorld,
    _check_height,
    _check_helmet,
)
from robot_bridge.scene_base import ParallaxAcquisition, SceneBase
from robot_bridge.tasks.base import network_angles

__all__ = [
    "BASELINE_M",
    "MobileOpeningScene",
    "body_lintel_range_m",
    "true_clearance_m",
]

#: The baseline E of the opening's parallax: a drive along the direction of travel (m), so
#: that k over the body's lintels lies in the PB's range (1 to 5.45) at 20 deg.
BASELINE_M = 0.17


class MobileOpeningScene(SceneBase):
    """Stretch before a lintel: the approach, the parallax and the upright pass (see the
    module). Parameters as `robot_bridge.opening.OpeningScene`'s, without ``dt_s`` (the
    base is position-controlled: a keyword it does not take is refused, not ignored);
    ``pass_m`` the drive of a pass."""

    #: Drawn by `robot_bridge.viz.draw_side_mobile` (a wheeled body seen from the side).
    side_view = True

    def __init__(
        self,
        lintel_height_m: float = 1.5,
        seed=None,
        *,
        start_m: float = 0.9,
        head_extension_m: float = 0.0,
        elevation_deg: float = 20.0,
        centroid_noise_px: float = 0.0,
        frames_per_look: int = 4,
        pass_m: float = 1.1,
        body=None,
    ) -> None:
        self.body = load_body("hello_robot_stretch" if body is None else body)
        if self.body.kind != "mobile_manipulator" or not self.body.params.has_side_view:
            raise ValueError(
                f"the opening of a wheeled body needs its side view ([side_view] in its "
                f"description); body {self.body.name} has none"
            )
        self.behaviour = self.body.behaviour
        c = self.body.camera  # on its side: its long side (1280 px, 69.4 deg) is vertical
        self.camera_params = dataclasses.replace(
            c, width_px=c.height_px, height_px=c.width_px, hfov_deg=c.vfov_deg, vfov_deg=c.hfov_deg
        )
        self.camera = PinholeCamera(
            self.camera_params, centroid_noise_px, np.random.default_rng(seed)
        )
        self.lintel_height_m = _check_height(lintel_height_m)
        self.start_m = check_number("MobileOpeningScene", "start_m", start_m, ge=0.1, le=2.0)
        self.head_extension_m = _check_helmet(head_extension_m)
        self.elevation_deg = check_number(
            "OpeningScene", "elevation_deg", elevation_deg, gt=5, lt=40
        )
        self.pass_m = check_number("MobileOpeningScene", "pass_m", pass_m, gt=0, le=5)
        self.frames_per_look = check_int(
            "MobileOpeningScene", "frames_per_look", frames_per_look, ge=1, le=100
        )
        self.time_s = 0.0
        self.last_acquisition, self.last_size_px = None, float("nan")
        self._build_space()

    def _build_space(self) -> None:
        self.space = pymunk.Space()
        self.robot = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        p = self.body.params
        boxes = [getattr(p, k) for k in SIDE_BOXES]
        if self.head_extension_m > 0:
            back, front, _, top = p.side_head_m
            boxes.append((back, front, top, top + self.head_extension_m))
        self.shapes = [
            pymunk.Poly(self.robot, [(a, c), (b, c), (b, d), (a, d)]) for a, b, c, d in boxes
        ]
        self.space.add(self.robot, *self.shapes)
        self.x_m = 0.0
        front = max(b for _, b, _, _ in boxes)
        self.world = OpeningWorld(self.space, front + self.start_m, self.lintel_height_m)

    def set_lintel(self, height_m: float, start_m: float | None = None) -> None:
        """A new lintel ``height_m`` (m) high (and its start distance ``start_m``, m), the robot
        put back at the start."""
        self.lintel_height_m = _check_height(height_m)
        if start_m is not None:
            self.start_m = check_number("MobileOpeningScene", "start_m", start_m, ge=0.1, le=2.0)
        self._build_space()
        self.last_acquisition = None

    def set_helmet(self, head_extension_m: float) -> None:
        """Put on (or take off) the helmet (m); takes effect with the next `set_lintel`."""
        self.head_extension_m = _check_helmet(head_extension_m)

    # --- the senses and the drives ------------------------------------------------------------
    def camera_position(self) -> np.ndarray:
        """The camera in the side view, m (proprioception)."""
        x, z = self.body.params.side_camera_m
        return np.array([self.x_m + x, z])

    def detect(self):
        """The mark's detection, the head tilted up by `elevation_deg`."""
        return self.camera.look(
            self.camera_position(),
            math.radians(self.elevation_deg),
            self.world.ball_position(),
            self.world.radius_m,
        )

    def _drive(self, distance_m: float) -> bool:
        """Drive ``distance_m`` (m) in steps of at most 5 mm; False at the first contact."""
        n = max(1, math.ceil(abs(distance_m) / 0.005))
        for _ in range(n):
            self.x_m += distance_m / n
            self.robot.position = (self.x_m, 0.0)
            self.space.reindex_shapes_for_body(self.robot)
            if self.touching():
                return False
        self.time_s += abs(distance_m) / self.behaviour.drive_speed_m_s
        return True

    def touching(self) -> bool:
        """Whether any of the robot's shapes touches the lintel (pymunk's shape query)."""
        return any(q.shape in self.shapes for q in self.space.shape_query(self.world.lintel))

    def approach(self) -> float:
        """Drive towards the lintel, a frame at a time, until the mark is `elevation_deg` up
        in the image (or lost, or after ``start_m``); the distance driven (m)."""
        m, walked = self.behaviour, 0.0
        frame = m.drive_speed_m_s / m.frame_rate_hz
        target = math.radians(self.elevation_deg)
        while walked < self.start_m:
            d = self.detect()
            if not d.visible or d.elevation_rad >= target:
                break
            self._drive(frame)
            walked += frame
        return walked

    def acquire_parallax(self) -> tuple[float, float, float]:
        """Back up by `BASELINE_M`, look, drive it forward, look: the angles from the
        direction of travel (rad) and E (m), as `robot_bridge.CatchScene.acquire_parallax`."""
        views = []
        for drive in (-BASELINE_M, BASELINE_M):
            self._drive(drive)
            self.time_s += self.behaviour.settle_s
            views.append((self._averaged(self.detect()), self.camera_position()))
        (d1, p1), (d2, p2) = views
        nan = float("nan")
        alpha = d1.elevation_rad if d1.visible else nan  # the direction of travel is +x
        beta = d2.elevation_rad if d2.visible else nan
        E = float(np.linalg.norm(p2 - p1))
        self.last_acquisition = ParallaxAcquisition(
            alpha, beta, E, tuple(p1), tuple(p2), alpha, beta, tuple(self.world.ball_position())
        )
        self.last_size_px = d2.size_px if d2.visible else nan
        return alpha, beta, E

    def pass_through(self, option: str) -> bool:
        """Drive `pass_m` forward (``"upright"``: the only pass); True without contact."""
        if option != "upright":
            raise ValueError(f"{self.body.name} has only the upright pass, got {option!r}")
        return not self.touching() and self._drive(self.pass_m)

    def true_clearance_m(self, option: str = "upright") -> float:
        """The largest lintel height (m) that touches the body in the pass (see
        `true_clearance_m`)."""
        return true_clearance_m(self, option)


@functools.lru_cache(maxsize=32)
def _true_clearance(body, helmet: float) -> float:
    def touches(h: float) -> bool:
        scene = MobileOpeningScene(h, 0, start_m=0.15, head_extension_m=helmet, body=body)
        scene.pass_m = 0.45
        return not scene.pass_through("upright")

    return bisect_boundary(touches, 0.5, 1.95)


def true_clearance_m(scene: MobileOpeningScene, option: str = "upright") -> float:
    """The largest lintel height (m) that touches the body in the upright pass, found by
    bisection (0.5 mm) on throw-away scenes judged by the physics. For evaluation only."""
    if option != "upright":
        raise ValueError(f"{scene.body.name} has only the upright pass, got {option!r}")
    return _true_clearance(scene.body, scene.head_extension_m)


def noise_free_k(body, h: float, helmet: float = 0.0, elevation_deg: float = 20.0) -> float:
    """k = D/E through a noise-free camera after the approach to a lintel ``h`` (m) high
    (NaN without a usable parallax). For the range and the tests only."""
    scene = MobileOpeningScene(
        h, 0, head_extension_m=helmet, elevation_deg=elevation_deg, body=body
    )
    scene.approach()
    angles = network_angles(*scene.acquire_parallax()[:2])
    return float("nan") if angles is None else parallax_ratio(*angles)


@functools.lru_cache(maxsize=32)
def _lintel_range(body, helmets: tuple[float, ...]) -> tuple[float, float]:
    clear = max(_true_clearance(body, e) for e in helmets)
    hi = math.floor(100 * clear * (1 + LINTEL_HEADROOM) + 1e-6) / 100
    k_min = ParallaxParams().k_min
    lo = math.ceil(100 * body.params.side_camera_m[1]) / 100
    while not noise_free_k(body, lo, max(helmets)) >= k_min:  # at most (hi - lo) / 1 cm tries
        lo = round(lo + 0.01, 2)
        if lo > hi:
            raise ValueError(
                f"body {body.name}: no lintel up to {hi:.2f} m gives a k the PB resolves "
                f"(at least {k_min}) at its approach's elevation; it has no lintel range"
            )
    return lo, hi


def body_lintel_range_m(body=None, helmets=(0.0,)) -> tuple[float, float]:
    """The lintel heights (m) a mobile body meets, with any of ``helmets`` (m) on: from the
    lowest, to the centimetre, whose mark the noise-free approach and parallax give a k the
    PB resolves (at least its lowest, 1), to the highest true clearance (the tallest helmet)
    and `~robot_bridge.opening.LINTEL_HEADROOM` more, to the centimetre below (as a
    humanoid's, `robot_bridge.opening.body_lintel_range_m`). Stretch with no helmet or the
    6 cm one: see docs/multiple_outputs.md."""
    helmets = tuple(sorted({_check_helmet(e) for e in helmets}))
    if not helmets:
        raise ValueError("body_lintel_range_m needs at least one helmet height, got none")
    return _lintel_range(load_body("hello_robot_stretch" if body is None else body), helmets)
