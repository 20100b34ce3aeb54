"""Tests of robot_bridge.viz: the side-view picture."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from robot_bridge import viz  # noqa: E402
from robot_bridge.scene import CatchScene  # noqa: E402


def test_draw_saves_a_png_with_robot_ball_and_rays(tmp_path):
    s = CatchScene(0.12, 0.3, seed=0)
    s.acquire_parallax()
    ax = viz.draw(s)
    assert len(ax.patches) >= 4  # foot, torso, head boxes and the ball
    assert len(ax.lines) >= 8  # limbs, tool and rays
    out = tmp_path / "side.png"
    ax.figure.savefig(out, dpi=60)
    assert out.stat().st_size > 5000
    plt.close(ax.figure)


def test_draw_into_given_axes_leaves_the_scene_alone():
    s = CatchScene(0.0, 0.4, seed=0)
    before = s.world.ball_position().copy(), s.robot.camera_position().copy()
    fig, ax = plt.subplots()
    assert viz.draw(s, ax=ax) is ax
    assert (s.world.ball_position() == before[0]).all()
    assert (s.robot.camera_position() == before[1]).all()
    plt.close(fig)
