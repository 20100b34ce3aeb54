"""Side-view drawing of a `CatchScene`: robot, ball, ground and camera rays (matplotlib).

This is the only module of robot_bridge that imports a renderer.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

# No backend is chosen here: in Jupyter the inline backend draws, on a headless machine
# matplotlib falls back to Agg by itself, and the tests select Agg.
import matplotlib.pyplot as plt
import numpy as np
import pymunk
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Polygon

if TYPE_CHECKING:  # pragma: no cover
    from robot_bridge.scene import CatchScene

__all__ = ["draw", "animate", "draw_side_mobile", "draw_top"]


def draw(scene: CatchScene, ax: Axes | None = None, *, rays: bool = True) -> Axes:
    """Draw the scene as seen from the side, in metres.

    Parameters
    ----------
    scene : CatchScene
        Drawn as it is now; not modified.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure is made if None.
    rays : bool
        Draw the camera rays to the ball: of the last `acquire_parallax` (standing and
        crouched camera, and the baseline E) if there was one, else from the camera now.

    Returns
    -------
    matplotlib.axes.Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 3.6))
    if getattr(scene, "side_view", False):  # a wheeled body in side view (the opening)
        return draw_side_mobile(scene, ax, rays=rays)
    if getattr(scene, "body", None) is not None and scene.body.kind == "mobile_manipulator":
        return draw_top(scene, ax, rays=rays)
    robot = scene.robot
    toe = robot.toe_x()
    ball = scene.world.ball_position()
    x_max = max(ball[0] + 0.1, toe + 0.5)
    spans = getattr(scene.world, "floor_spans", None)
    if spans is None:  # one flat ground
        ax.axhspan(-0.05, 0.0, color="0.8", zorder=0)
        ax.axhline(0.0, color="0.4", lw=1.0, zorder=1)
    else:  # floor blocks with a gap between them (robot_bridge.stride.GapWorld)
        for x0, x1 in spans():
            ax.fill_between([x0, x1], -0.1, 0.0, color="0.8", zorder=0)
            ax.plot([x0, x1], [0.0, 0.0], color="0.4", lw=1.0, zorder=1)
    for shape in robot.all_shapes():
        body = shape.body
        if isinstance(shape, pymunk.Segment):
            a = body.local_to_world(shape.a)
            b = body.local_to_world(shape.b)
            width_pt = 2 * shape.radius * 72 / 0.0254 * _points_per_metre(ax)
            color = "tab:orange" if shape.radius < robot.params.limb_radius_m else "0.25"
            ax.plot(
                [a.x, b.x],
                [a.y, b.y],
                color=color,
                lw=max(width_pt, 1.5),
                solid_capstyle="round",
                zorder=3,
            )
        elif isinstance(shape, pymunk.Poly):
            pts = [body.local_to_world(v) for v in shape.get_vertices()]
            ax.add_patch(
                Polygon([(p.x, p.y) for p in pts], closed=True, fc="0.55", ec="0.2", zorder=2)
            )
    ax.add_patch(Circle(tuple(ball), scene.world.radius_m, fc="red", ec="darkred", zorder=4))
    cam = robot.camera_position()
    ax.plot(*cam, "o", color="tab:blue", ms=4, zorder=5)
    acq = scene.last_acquisition
    if rays:
        if acq is not None:
            _acquisition(ax, acq, ("t1 (stand)", "t2 (crouch)"), (-55, 4), (-62, 0), ".1f")
        else:
            ax.plot([cam[0], ball[0]], [cam[1], ball[1]], "--", color="tab:blue", lw=0.8)
        pitch = robot.head_pitch()
        half = math.radians(scene.camera_params.vfov_deg) / 2
        for a in (pitch - half, pitch + half):
            ax.plot(
                [cam[0], cam[0] + 0.12 * math.cos(a)],
                [cam[1], cam[1] + 0.12 * math.sin(a)],
                color="tab:blue",
                lw=0.5,
                alpha=0.6,
            )
    gap = getattr(scene.world, "gap_m", None)
    ax.annotate(
        f"ball {scene.ball_distance_m * 100:.1f} cm from the toes"
        if gap is None
        else f"gap {gap * 100:.1f} cm",
        (ball[0], 2 * scene.world.radius_m),
        textcoords="offset points",
        xytext=(-40, 10),
        fontsize=7,
    )
    ax.set_xlim(toe - 0.25, x_max)
    ax.set_ylim(-0.1 if spans is not None else -0.05, 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    tool = robot.params.tool_length_m
    ax.set_title(
        f"Darwin-OP side view, tool {tool * 100:.0f} cm"
        if gap is None
        else "Darwin-OP side view at a gap",
        fontsize=9,
    )
    return ax


def draw_side_mobile(scene, ax: Axes | None = None, *, rays: bool = True) -> Axes:
    """Draw a wheeled body before a lintel in side view
    (`robot_bridge.mobile_opening.MobileOpeningScene`), in metres: its boxes (the helmet's
    too), the lintel and its mark, the camera and the rays of the last parallax."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 3.6))
    world = scene.world
    for x0, x1 in world.floor_spans():
        ax.fill_between([x0, x1], -0.1, 0.0, color="0.8", zorder=0)
        ax.plot([x0, x1], [0.0, 0.0], color="0.4", lw=1.0, zorder=1)
    for shape in scene.shapes:
        pts = [shape.body.local_to_world(v) for v in shape.get_vertices()]
        ax.add_patch(Polygon([(p.x, p.y) for p in pts], closed=True, fc="0.55", ec="0.2", zorder=2))
    pts = world.lintel.get_vertices()
    ax.add_patch(Polygon([(p.x, p.y) for p in pts], closed=True, fc="0.3", ec="0.1", zorder=2))
    mark = world.ball_position()
    # the mark, a marker of its own too: at a metre and a half it is a pixel wide
    ax.add_patch(Circle(tuple(mark), world.radius_m, fc="red", ec="darkred", zorder=4))
    ax.plot(*mark, "o", color="red", ms=4, zorder=4)
    cam = scene.camera_position()
    ax.plot(*cam, "o", color="tab:blue", ms=4, zorder=5)
    acq = scene.last_acquisition
    if rays and acq is not None:
        _acquisition(ax, acq, ("t1", "t2"), (-20, 6), (-40, -14), ".1f")
    elif rays:
        ax.plot([cam[0], mark[0]], [cam[1], mark[1]], "--", color="tab:blue", lw=0.8)
    xs = [p.x for s in scene.shapes for p in (s.body.local_to_world(v) for v in s.get_vertices())]
    ax.set_xlim(min(xs) - 0.2, max(mark[0], max(xs)) + 0.4)
    ax.set_ylim(-0.1, max(world.height_m + 0.3, max(cam[1], mark[1]) + 0.2))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{scene.body.title} side view, lintel {100 * world.height_m:.1f} cm", fontsize=9)
    return ax


def draw_top(scene, ax: Axes | None = None, *, rays: bool = True) -> Axes:
    """Draw a mobile manipulator's scene (`robot_bridge.mobile.DriveByScene`) from above,
    in metres: the base, the arm as extended now, the ball, the camera and, with ``rays``,
    the two views of the last parallax acquisition and the baseline E."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 3.6))
    p = scene.params
    corners = [
        scene._to_world(x, y)
        for x, y in (
            (p.base_front_m, p.base_half_width_m),
            (-p.base_back_m, p.base_half_width_m),
            (-p.base_back_m, -p.base_half_width_m),
            (p.base_front_m, -p.base_half_width_m),
        )
    ]
    ax.add_patch(Polygon(corners, closed=True, fc="0.55", ec="0.2", zorder=2))
    root = scene._to_world(p.arm_x_m, p.arm_root_y_m - scene.extension_m)
    tip = scene._to_world(p.arm_x_m, p.arm_root_y_m - scene.extension_m - p.gripper_length_m)
    mast = scene._to_world(p.arm_x_m, -p.base_half_width_m + 0.04)
    ax.plot(*zip(mast, root, strict=True), color="0.25", lw=3, zorder=3)
    ax.plot(*zip(root, tip, strict=True), color="0.1", lw=2, zorder=3)
    if p.tool_length_m > 0:
        end = scene._to_world(
            p.arm_x_m,
            p.arm_root_y_m - scene.extension_m - p.gripper_length_m - p.tool_length_m,
        )
        ax.plot(*zip(tip, end, strict=True), color="tab:orange", lw=1.5, zorder=3)
    ball = scene.world.ball_position()
    ax.add_patch(Circle(tuple(ball), scene.world.radius_m, fc="red", ec="darkred", zorder=4))
    cam = scene.camera_position()
    ax.plot(*cam, "o", color="tab:blue", ms=4, zorder=5)
    acq = scene.last_acquisition
    if rays and acq is not None:
        _acquisition(ax, acq, ("t1", "t2"), (-4, 6), (-20, 8), ".0f")
    elif rays:
        ax.plot([cam[0], ball[0]], [cam[1], ball[1]], "--", color="tab:blue", lw=0.8)
    ax.annotate(
        f"ball {scene.ball_distance_m * 100:.1f} cm from the fingertips",
        tuple(ball),
        textcoords="offset points",
        xytext=(-60, -14),
        fontsize=7,
    )
    xs = [c[0] for c in corners] + [ball[0]]
    ys = [c[1] for c in corners] + [ball[1], tip[1]]
    ax.set_xlim(min(xs) - 0.2, max(xs) + 0.2)
    ax.set_ylim(min(ys) - 0.15, max(ys) + 0.15)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), the direction of travel")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{scene.body.title} from above, tool {p.tool_length_m * 100:.0f} cm", fontsize=9)
    return ax


def _acquisition(ax: Axes, acq, labels, label_at, e_at, e_format: str) -> None:
    """The rays of a parallax acquisition from both camera positions to the ball, and the
    baseline E between them."""
    for p, label in zip((acq.p1, acq.p2), labels, strict=True):
        ax.plot([p[0], acq.ball[0]], [p[1], acq.ball[1]], "--", color="tab:blue", lw=0.8, zorder=1)
        ax.plot(*p, "o", mfc="none", color="tab:blue", ms=5)
        ax.annotate(label, p, textcoords="offset points", xytext=label_at, fontsize=7)
    ax.plot([acq.p1[0], acq.p2[0]], [acq.p1[1], acq.p2[1]], color="tab:green", lw=1.5)
    mid = 0.5 * (np.array(acq.p1) + np.array(acq.p2))
    ax.annotate(
        f"E = {acq.E_m * 100:{e_format}} cm",
        mid,
        textcoords="offset points",
        xytext=e_at,
        fontsize=7,
        color="tab:green",
    )


def _points_per_metre(ax: Axes) -> float:
    """Rough scale (inches of figure per metre of data) for line widths of capsules."""
    fig = ax.figure
    width_in = fig.get_figwidth() * ax.get_position().width
    x0, x1 = ax.get_xlim()
    span = abs(x1 - x0) if x1 != x0 else 1.0
    return 0.0254 * width_in / max(span, 0.75)


def animate(scene: CatchScene, action, path=None, *, frame_s: float = 0.05) -> bytes:
    """A GIF of ``action(scene)`` in side view: a frame every ``frame_s`` of simulated time.

    Frames are drawn by :func:`draw` from an observer of the scene's steps
    (``CatchScene.observe``), so the motor programs run unchanged. Returns the GIF's bytes
    and, with ``path``, writes them there atomically.
    """
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    if not frame_s > 0:
        raise ValueError(f"frame_s must be > 0 (s), got frame_s={frame_s!r}")
    frames: list = []

    def capture(s) -> None:
        fig = Figure(figsize=(4.5, 2.8), dpi=72)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        draw(s, ax, rays=False)
        ax.set_title(f"t = {s.time_s:.2f} s", fontsize=8)
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("P"))

    stop = scene.observe(capture, every_s=frame_s)
    try:
        action(scene)
    finally:
        stop()
    if not frames:
        raise ValueError("the action ran no simulated time: nothing to animate")
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=int(frame_s * 1000),
        loop=0,
    )
    data = buf.getvalue()
    if path is not None:
        from cx_bodysize.io import atomic_write_bytes

        atomic_write_bytes(path, data)
    return data
