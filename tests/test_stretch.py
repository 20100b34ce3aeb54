"""Hello Robot Stretch, a body of another kind (robot_bridge.drive, robot_bridge.mobile): its
description, the tasks it can and cannot do, its parallax (a drive past the ball), its reach
found by its own physics, the camera's judgement, and the same brain learning on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomli_w
import tomllib

from cx_bodysize.pb import parallax_ratio
from cx_bodysize.validation import ParamError
from robot_bridge.bodies import BodyError, from_document, load_body
from robot_bridge.mobile import DriveByScene
from robot_bridge.scene import CatchScene, scene_class
from robot_bridge.tasks.base import network_angles
from robot_bridge.tasks.catch import CatchConfig, CatchEnv
from robot_bridge.tasks.gap import GapRobotConfig
from robot_bridge.tasks.opening import OpeningConfig

NAME = "hello_robot_stretch"


def test_it_loads_as_a_mobile_manipulator_and_round_trips(tmp_path):
    body = load_body(NAME)
    assert body.kind == "mobile_manipulator"
    assert body.has("drive") and not body.has("walk") and not body.has("step")
    again = from_document(tomllib.loads(tomli_w.dumps(body.document())))
    assert again.params == body.params and again.behaviour == body.behaviour
    assert again.camera == body.camera
    assert scene_class(body) is DriveByScene and scene_class("darwin_op2") is CatchScene


def test_tasks_it_cannot_do_are_refused_in_one_line():
    with pytest.raises(ParamError) as info:
        GapRobotConfig(body=NAME)
    message = str(info.value)
    assert message.endswith(f"gap crossing needs a step program; body {NAME} has none")
    assert "\n" not in message
    with pytest.raises(ParamError) as info:
        OpeningConfig(body=NAME, passes="upright,crouched")
    message = str(info.value)
    assert message.endswith(
        f"needs a pass program (a crouched pass); body {NAME} has none: it cannot lower itself"
    )
    assert "\n" not in message
    OpeningConfig(body=NAME)  # the opening's upright neuron needs a walk or a drive
    CatchConfig(body=NAME)  # the catch needs a walk or a drive


def _bad(change, tmp_path):
    doc = load_body(NAME).document()
    change(doc)
    path = tmp_path / "stretch.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    with pytest.raises(BodyError) as info:
        load_body(path)
    message = str(info.value)
    assert message.startswith(str(path.resolve())), message
    return message


def test_a_bad_description_is_named(tmp_path):
    assert "missing arm.arm_travel_m" in _bad(lambda d: d["arm"].pop("arm_travel_m"), tmp_path)
    message = _bad(lambda d: d["arm"].update(arm_travel_m=-0.5), tmp_path)
    assert "[arm] MobileParams.arm_travel_m must be > 0, got -0.5" in message
    message = _bad(lambda d: d["motion"].update(place_bearing_deg=60.0), tmp_path)
    assert "needs place_bearing_deg < acquire_bearing_deg" in message
    message = _bad(lambda d: d["camera"].update(link="mast"), tmp_path)
    assert "camera.link must be 'head' for a mobile_manipulator body, got 'mast'" in message


@pytest.fixture(scope="module")
def reaches():
    return {
        tool: DriveByScene(tool, 0.3, seed=0, step_noise=0.0).true_reach_m() for tool in (0, 0.12)
    }


def test_the_true_reach_is_found_by_the_physics(reaches):
    """The arm's travel plus the ball's radius, found by touching balls in the physics;
    the 12 cm tool adds its length."""
    p = load_body(NAME).params
    assert reaches[0] == pytest.approx(p.arm_travel_m + 0.035, abs=0.005)
    assert reaches[0.12] - reaches[0] == pytest.approx(0.12, abs=0.005)


def test_the_parallax_is_a_drive_past_the_ball():
    """E is the drive along the heading; the first view is at the acquisition bearing; the
    angles the network gets give Eq. 1's D/E of the camera's true distance, and k grows
    with the ball's distance across the direction of travel."""
    scene = DriveByScene(0.0, 0.3, seed=1, step_noise=0.0)
    motion = load_body(NAME).behaviour
    ks = []
    for d in (0.2, 0.4, 0.6, 0.8):
        scene.place_ball(d)
        alpha, beta, E = scene.acquire_parallax()
        acq = scene.last_acquisition
        assert E == pytest.approx(motion.parallax_drive_m, rel=1e-9)
        assert acq.p2[1] == pytest.approx(acq.p1[1], abs=1e-9)  # along the heading, +x
        assert abs(alpha) == pytest.approx(motion.acquire_bearing_rad, abs=math.radians(1.5))
        k = parallax_ratio(*network_angles(alpha, beta))
        assert k == pytest.approx(scene.camera_to_ball_m() / E, rel=0.01)
        ks.append(k)
    assert ks == sorted(ks) and ks[0] < 2.5 < ks[-1]


def test_the_camera_judges_the_touch(reaches):
    """A ball inside the reach is touched and the camera sees it move; one beyond is not."""
    for d, touched in ((reaches[0] - 0.05, True), (reaches[0] + 0.05, False)):
        scene = DriveByScene(0.0, d, seed=2, centroid_noise_px=0.5)
        scene.acquire_parallax()
        start = scene.world.ball_position()
        assert scene.attempt_catch() is touched
        moved = float(np.linalg.norm(scene.world.ball_position() - start)) > 1e-3
        assert moved is touched


def test_an_approach_is_a_sidestep_towards_the_ball():
    scene = DriveByScene(0.0, 0.8, seed=3)
    before = scene.ball_distance_m
    scene.approach(4)
    assert scene.ball_distance_m == pytest.approx(before - 4 * 0.025, abs=0.015)
    assert abs(scene.pose[2]) < math.radians(3)  # heading as before, within the turn noise


def test_the_catch_env_on_stretch_passes_the_checker():
    from gymnasium.utils.env_checker import check_env

    env = CatchEnv(CatchConfig(body=NAME, balls=2, max_trials=20))
    check_env(env, skip_render_check=True)
    env = CatchEnv(CatchConfig(body=NAME, balls=1, max_trials=3), render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0


@pytest.mark.slow
def test_the_same_brain_learns_stretchs_reach():
    """One seed (seed 11, outside the tuning seeds and the 20-seed table's 200-219): the
    learned reach within 10% of the true reach, with and without the tool, and V_th
    lower with the tool (the larger reach)."""
    from robot_bridge.experiments.catch import run_catch

    out = {}
    for tool in (0.0, 0.12):
        result = run_catch(CatchConfig(body=NAME, tool_length_m=tool), seed=11, figures=False)
        out[tool] = result.summary
        assert abs(result.summary["learned_reach_error"]) <= 0.10, result.summary
    assert out[0.12]["v_th_final"] < out[0.0]["v_th_final"]
