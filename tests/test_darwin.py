"""Tests of robot_bridge.darwin: parameters, the articulated body, stability, postures."""

import math

import numpy as np
import pymunk
import pytest

from robot_bridge.darwin import (
    CROUCH,
    JOINT_LIMITS_RAD,
    JOINTS,
    REACH_UP,
    STAND,
    DarwinOP,
    DarwinOPParams,
    center_of_mass,
    forward_kinematics,
)
from robot_bridge.scene import CatchScene


def test_standing_10_s_is_stable():
    scene = CatchScene(0.0, 0.5, seed=0)
    torso = scene.robot.bodies["torso"]
    p0, a0 = np.array(torso.position), torso.angle
    scene.step(int(round(10.0 / scene.dt_s)))
    drift = np.linalg.norm(np.array(torso.position) - p0)
    assert drift < 0.01
    assert abs(math.degrees(torso.angle - a0)) < 3.0
    assert not scene.fallen


def test_parts_share_one_collision_group():
    space = pymunk.Space()
    robot = DarwinOP(space, DarwinOPParams(tool_length_m=0.12))
    groups = {s.filter.group for s in robot.all_shapes()}
    assert groups == {robot.filter.group} and robot.filter.group != 0
    assert len(robot.all_shapes()) == 8  # seven links and the tool


def test_simulated_body_matches_kinematics_after_settling():
    scene = CatchScene(0.0, 0.5, seed=0)
    fk = forward_kinematics(scene.params, scene.robot.joint_angles(), scene.robot.bodies["foot"].position.x)
    for name, body in scene.robot.bodies.items():
        assert np.allclose(body.position, fk[name][0], atol=2e-3), name


@pytest.mark.parametrize("posture", [STAND, CROUCH, REACH_UP])
def test_postures_keep_centre_of_mass_over_the_foot(posture):
    p = DarwinOPParams(tool_length_m=0.2)
    com = center_of_mass(p, posture)
    heel = p.ankle_to_toe_m - p.foot_length_m
    assert heel + 0.01 < com[0] < p.ankle_to_toe_m - 0.01
    for joint, value in zip(JOINTS, posture, strict=True):
        lo, hi = JOINT_LIMITS_RAD[joint]
        assert lo <= value <= hi, joint


def test_crouch_displaces_the_camera_by_a_plausible_E():
    scene = CatchScene(0.0, 0.5, seed=0)
    p1 = scene.robot.camera_position()
    scene.crouch()
    p2 = scene.robot.camera_position()
    E = np.linalg.norm(p2 - p1)
    assert 0.05 <= E <= 0.15
    assert p2[1] < p1[1] - 0.05  # mostly downwards
    assert not scene.fallen


def test_servos_track_targets_within_limits():
    scene = CatchScene(0.0, 0.5, seed=0)
    scene.crouch()
    err = np.abs(np.array(scene.robot.joint_angles()) - np.array(scene.robot.targets))
    assert err.max() < math.radians(1.0)


@pytest.mark.parametrize(
    "field, value",
    [
        ("shank_length_m", -0.093),
        ("forearm_length_m", 0.0),
        ("tool_length_m", -0.01),
        ("tool_length_m", 0.9),
        ("torso_mass_kg", float("nan")),
        ("ankle_to_toe_m", 0.5),
    ],
)
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        DarwinOPParams(**{field: value})


def test_params_are_frozen():
    p = DarwinOPParams()
    with pytest.raises(AttributeError):
        p.tool_length_m = 0.1  # type: ignore[misc]
