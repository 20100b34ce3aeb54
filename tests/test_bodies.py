"""Bodies as data (robot_bridge.bodies): the shipped descriptions, bad descriptions, the
motor programs a task needs, and a run's config.toml that records its body."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
import tomli_w
import tomllib

from cx_bodysize.experiment import load_config, run_and_write
from cx_bodysize.validation import ParamError
from robot_bridge.bodies import (
    BodyError,
    body_names,
    check_programs,
    default_body,
    from_document,
    load_body,
)
from robot_bridge.tasks.catch import CatchConfig
from robot_bridge.tasks.gap import GapRobotConfig


def _doc(name: str = "darwin_op2") -> dict:
    return load_body(name).document()


def _write(tmp_path, doc, name="body.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return path


def test_the_shipped_bodies_load_and_differ():
    assert {"darwin_op2", "robotis_op3"} <= set(body_names())
    darwin, op3 = load_body("darwin_op2"), load_body("robotis_op3")
    assert default_body() == darwin
    assert op3.params.thigh_length_m > darwin.params.thigh_length_m
    assert op3.params.limits.elbow_fixed and not darwin.params.limits.elbow_fixed


@pytest.mark.parametrize("name", ["darwin_op2", "robotis_op3"])
def test_a_description_round_trips(name, tmp_path):
    body = load_body(name)
    again = from_document(tomllib.loads(tomli_w.dumps(body.document())))
    assert again.params == body.params and again.camera == body.camera
    assert load_body(_write(tmp_path, body.document())).params == body.params


def test_an_unknown_body_lists_the_known_ones():
    with pytest.raises(
        BodyError, match=r"unknown body 'op9'; the bodies are darwin_op2, .*robotis_op3"
    ):
        load_body("op9")
    with pytest.raises(ParamError, match=r"CatchConfig\.body = 'op9': unknown body 'op9'"):
        CatchConfig(body="op9")


def _bad(doc_change, tmp_path):
    doc = _doc()
    doc_change(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(BodyError) as info:
        load_body(path)
    message = str(info.value)
    assert message.startswith(str(path.resolve())), message
    return message


def test_a_missing_field_is_named(tmp_path):
    message = _bad(lambda d: d["links"].pop("shank_length_m"), tmp_path)
    assert "missing links.shank_length_m" in message


def test_an_unknown_field_is_named(tmp_path):
    message = _bad(lambda d: d["masses"].update(tail_mass_kg=0.1), tmp_path)
    assert "unknown key masses.tail_mass_kg = 0.1" in message


@pytest.mark.parametrize(
    ("section", "field", "value"),
    [
        ("links", "shank_length_m", -0.093),
        ("links", "forearm_length_m", 0.0),
        ("masses", "torso_mass_kg", 0.0),
    ],
)
def test_a_zero_or_negative_length_or_mass_is_named(section, field, value, tmp_path):
    message = _bad(lambda d: d[section].update({field: value}), tmp_path)
    assert f"[{section}] HumanoidParams.{field} must be > 0, got {value!r}" in message


def test_a_camera_that_cannot_see_the_floor_is_refused(tmp_path):
    def up(d):
        d["postures"]["stand"]["head_pitch_deg"] = 60.0
        d["joints"]["neck"] = [0.5, 1.5]

    message = _bad(up, tmp_path)
    assert "camera cannot see the floor ahead" in message and "head_pitch_deg = 60.0" in message


def test_joint_limits_that_put_a_posture_out_of_reach_are_refused(tmp_path):
    message = _bad(lambda d: d["joints"].update(knee=[-0.1, 1.0]), tmp_path)
    assert re.search(r"postures\.crouch out of its joint limits: knee = 2\.094 rad", message), (
        message
    )


def test_an_unknown_program_and_a_broken_file_are_refused(tmp_path):
    assert "unknown program 'fly'" in _bad(lambda d: d["programs"].append("fly"), tmp_path)
    path = tmp_path / "broken.toml"
    path.write_text("name = [", encoding="utf-8")
    with pytest.raises(BodyError, match="not a TOML body description"):
        load_body(path)
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(BodyError, match="must be a regular file"):
        load_body(folder)


def test_a_task_refuses_a_body_without_its_program_in_one_line(tmp_path):
    doc = _doc()
    doc["name"] = "no_legs"
    doc["programs"] = ["stand", "parallax", "reach", "walk"]
    path = _write(tmp_path, doc)
    with pytest.raises(ParamError) as info:
        GapRobotConfig(body=str(path))
    assert str(info.value).endswith("gap crossing needs a step program; body no_legs has none")
    assert "\n" not in str(info.value)
    CatchConfig(body=str(path))  # the catch needs no step
    check_programs(load_body(path), "the catch", ("reach", "walk"))  # it has both


@pytest.mark.parametrize("name", ["darwin_op2", "robotis_op3"])
def test_every_shipped_body_holds_its_crouch_still(name):
    """The servo gain of a body's description must hold its crouch still: the foot rocks by
    less than 0.01 rad peak to peak over one second (at 0.013 rad ROBOTIS OP3's camera moves
    the ball's image by more than the 3 px a touch is judged by)."""
    from robot_bridge.scene import CatchScene

    scene = CatchScene(0.12, 0.69, seed=0, step_noise=0.0, body=name)
    scene.crouch()
    scene.step(500)
    tilt = []
    for _ in range(100):
        scene.step(10)
        tilt.append(scene.robot.bodies["foot"].angle)
    assert np.ptp(tilt) < 0.01


def test_a_run_records_its_body_and_replays_it_after_the_file_changes(tmp_path):
    doc = _doc()
    doc["name"] = "my_robot"
    path = _write(tmp_path, doc, "my_robot.toml")
    config = dataclasses.replace(
        CatchConfig(), body=str(path), balls=1, max_trials=2, test_step_m=0.1
    )
    out = tmp_path / "run"
    run_and_write("catch", config, seed=3, out_dir=out, figures=False)
    recorded = tomllib.loads((out / "config.toml").read_text(encoding="utf-8"))
    assert recorded["config"]["body"] == str(path)
    assert recorded["body"]["name"] == "my_robot"
    assert recorded["body"]["links"]["forearm_length_m"] == doc["links"]["forearm_length_m"]
    # unchanged file: the config names the file
    _, _, same = load_config(out / "config.toml")
    assert same.body == str(path)
    # the file changes: the replay uses the description the run recorded
    doc["links"]["forearm_length_m"] = 0.2
    _write(tmp_path, doc, "my_robot.toml")
    _, _, replay = load_config(out / "config.toml")
    assert replay.body == str(out / "config.toml")
    assert (
        load_body(replay.body).params.forearm_length_m
        == recorded["body"]["links"]["forearm_length_m"]
    )
    assert load_body(path).params.forearm_length_m == 0.2
    # the file is gone: the replay still has the description the run recorded
    path.unlink()
    _, _, gone = load_config(out / "config.toml")
    assert gone.body == str(out / "config.toml")
    assert load_body(gone.body).name == "my_robot"


def test_the_parameter_classes_defaults_are_the_default_body_file():
    """CameraParams() and BehaviourParams() are darwin_op2.toml's figures, read from the file:
    catches a default typed in code that drifts from the description (issue 28: everything
    Darwin-specific in ``darwin_op2``), and a damaged file failing quietly."""
    from robot_bridge.camera import CameraParams
    from robot_bridge.default_body import DEFAULT_BODY_FILE, default_figures
    from robot_bridge.motion import BehaviourParams

    body = load_body("darwin_op2")
    assert BehaviourParams() == body.behaviour
    assert CameraParams() == dataclasses.replace(body.camera, quantise=False)
    # every field of both classes comes from the file
    motion = default_figures("motion", [f.name for f in dataclasses.fields(BehaviourParams)])
    assert motion == dataclasses.asdict(BehaviourParams())
    with pytest.raises(KeyError, match=r"darwin_op2\.toml: \[camera\] has no focal_mm"):
        default_figures("camera", ("width_px", "focal_mm"))
    assert DEFAULT_BODY_FILE.name == "darwin_op2.toml"


def test_a_mobile_bodys_parameter_classes_have_no_robots_figures():
    """MobileParams and DriveMotion take every figure from the description file (only the
    tool, which a scene sets, and the optional side view, empty, have defaults): catches a robot's numbers typed in code that
    drift from its file, as MobileParams' camera height once did (1.25 m against the file's
    1.27 m)."""
    from robot_bridge.drive import DriveMotion, MobileParams

    with pytest.raises(TypeError, match="missing"):
        MobileParams()
    with pytest.raises(TypeError, match="missing"):
        DriveMotion()
    defaults = {
        f.name: f.default
        for cls in (MobileParams, DriveMotion)
        for f in dataclasses.fields(cls)
        if f.default is not dataclasses.MISSING
    }
    # the tool (a scene sets it) and the optional side view (empty: none)
    assert defaults.pop("tool_length_m") == 0.0
    assert defaults == dict.fromkeys(
        ("side_base_m", "side_mast_m", "side_lift_m", "side_head_m", "side_camera_m"), ()
    )
    body = load_body("hello_robot_stretch")
    assert body.params.camera_height_m == 1.27 and body.params.tool_length_m == 0.0
