"""robot_bridge.bodies.urdf.from_urdf: URDFs the tests write, their faults, and the
ROBOTIS OP2 description (tests/data/darwin_op2.urdf)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from robot_bridge.bodies import BodyError, from_document, load_body
from robot_bridge.bodies.urdf import from_urdf, write_description

DATA = Path(__file__).parent / "data"


def _link(name, mass=0.0, com=(0, 0, 0), box=None, box_at=(0, 0, 0)):
    inertial = (
        f'<inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{mass}"/>'
        '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>'
        if mass
        else ""
    )
    collision = (
        f'<collision><origin xyz="{box_at[0]} {box_at[1]} {box_at[2]}"/><geometry>'
        f'<box size="{box[0]} {box[1]} {box[2]}"/></geometry></collision>'
        if box
        else ""
    )
    return f'<link name="{name}">{inertial}{collision}</link>'


def _joint(name, parent, child, xyz, axis=(0, 1, 0), kind="revolute", limit=(-2.9, 2.9)):
    lim = (
        f'<limit lower="{limit[0]}" upper="{limit[1]}" effort="5" velocity="5"/>'
        if kind == "revolute"
        else ""
    )
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{lim}</joint>'
    )


def write_humanoid(path, p, *, knee_axis=(0, 1, 0), camera=True, arms=True):
    """A URDF of the side view's humanoid `p` (HumanoidParams): both legs and arms, the
    masses of one side at half the lumped ones, the torso frame at the hip + hip_to_torso."""
    parts = [_link("torso", p.torso_mass_kg, (0, 0, p.torso_com_m - p.hip_to_torso_frame_m))]
    for side, y in (("r", -0.04), ("l", 0.04)):
        parts += [
            _link(f"{side}_thigh", p.thigh_mass_kg / 2, (0, 0, -p.thigh_length_m / 2)),
            _link(f"{side}_shank", p.shank_mass_kg / 2, (0, 0, -p.shank_length_m / 2)),
            _link(
                f"{side}_foot",
                p.foot_mass_kg / 2,
                (0, 0, -p.ankle_height_m / 2),
                box=(p.foot_length_m, 0.06, p.foot_thickness_m),
                box_at=(
                    p.ankle_to_toe_m - p.foot_length_m / 2,
                    0,
                    -p.ankle_height_m + p.foot_thickness_m / 2,
                ),
            ),
            _joint(f"{side}_hip_pitch", "torso", f"{side}_thigh", (0, y, -p.hip_to_torso_frame_m)),
            _joint(
                f"{side}_knee",
                f"{side}_thigh",
                f"{side}_shank",
                (0, 0, -p.thigh_length_m),
                knee_axis,
            ),
            _joint(f"{side}_ank_pitch", f"{side}_shank", f"{side}_foot", (0, 0, -p.shank_length_m)),
        ]
        if arms:
            parts += [
                _link(f"{side}_upper_arm", p.upper_arm_mass_kg / 2, (0, 0, -0.03)),
                _link(f"{side}_forearm", p.forearm_mass_kg / 2, (0, 0, -0.05)),
                _link(f"{side}_hand"),
                _joint(
                    f"{side}_sho_pitch",
                    "torso",
                    f"{side}_upper_arm",
                    (0, 2 * y, p.shoulder_above_torso_frame_m),
                ),
                _joint(
                    f"{side}_el",
                    f"{side}_upper_arm",
                    f"{side}_forearm",
                    (p.upper_arm_offset_m, 0, -p.upper_arm_length_m),
                ),
                _joint(
                    f"{side}_tip",
                    f"{side}_forearm",
                    f"{side}_hand",
                    (0, 0, -p.forearm_length_m),
                    kind="fixed",
                ),
            ]
    parts += [
        _link("head", p.head_mass_kg, (p.head_com_m[0], 0, p.head_com_m[1])),
        _joint("head_tilt", "torso", "head", (0, 0, p.neck_above_torso_frame_m), limit=(-1.0, 0.5)),
    ]
    if camera:
        parts += [
            _link("cam"),
            _joint(
                "cam_mount", "head", "cam", (p.camera_offset_m, 0, p.camera_height_m), kind="fixed"
            ),
        ]
    Path(path).write_text(f'<robot name="test_bot">{"".join(parts)}</robot>', encoding="utf-8")
    return path


def test_a_written_urdf_imports_to_its_own_figures(tmp_path):
    p = load_body("darwin_op2").params
    doc = from_urdf(write_humanoid(tmp_path / "bot.urdf", p))
    for key, value in doc["links"].items():
        if key in (
            "torso_depth_m",
            "limb_radius_m",
            "head_box_m",
            "foot_friction",
            "foot_thickness_m",
        ):
            continue  # the base's, not in a URDF
        assert value == pytest.approx(getattr(p, key), abs=1e-9), key
    for key in ("foot", "shank", "thigh", "torso", "head", "upper_arm", "forearm"):
        assert doc["masses"][f"{key}_mass_kg"] == pytest.approx(
            getattr(p, f"{key}_mass_kg"), abs=1e-9
        )
    assert doc["masses"]["torso_com_m"] == pytest.approx(p.torso_com_m, abs=1e-9)
    assert doc["camera"]["camera_offset_m"] == pytest.approx(p.camera_offset_m, abs=1e-9)
    assert doc["camera"]["camera_height_m"] == pytest.approx(p.camera_height_m, abs=1e-9)
    # the leg's chain runs up from the foot: a URDF knee turning about +y is ours negated
    assert doc["joints"]["knee"] == [-2.9, 2.9] and doc["joints"]["neck"] == [-0.5, 1.0]
    body = from_document(doc)  # the rest (postures, servos) is the base's: it builds
    path = write_description(doc, tmp_path / "test_bot.toml")
    assert load_body(path).params == body.params


def test_no_camera_link_no_arm_and_an_axis_outside_the_side_view_are_one_error_each(tmp_path):
    p = load_body("darwin_op2").params
    with pytest.raises(
        BodyError, match=r"bot\.urdf: no camera link: give camera_link \(the links are torso"
    ):
        from_urdf(write_humanoid(tmp_path / "bot.urdf", p, camera=False))
    with pytest.raises(BodyError, match=r"no camera link 'eye'; the links are"):
        from_urdf(write_humanoid(tmp_path / "bot.urdf", p), camera_link="eye")
    with pytest.raises(
        BodyError, match=r"no an arm chain: no joint is named like the shoulder pitch"
    ):
        from_urdf(write_humanoid(tmp_path / "bot.urdf", p, arms=False))
    with pytest.raises(
        BodyError,
        match=r"joint 'r_knee' \(the knee\) turns about \(1\.000, 0\.000, 0\.000\) in this pose: its axis lies outside the sagittal plane",
    ):
        from_urdf(write_humanoid(tmp_path / "bot.urdf", p, knee_axis=(1, 0, 0)))
    (tmp_path / "junk.urdf").write_text("<robot", encoding="utf-8")
    with pytest.raises(BodyError, match="not a URDF yourdfpy can read"):
        from_urdf(tmp_path / "junk.urdf")


#: ROBOTIS OP2 (darwin.urdf of bit-bots/robotis_op_common, BSD): its rest pose lowers the
#: arms, which hang 45 deg out at zero.
OP2 = {
    "pose": {"RShoulderRoll": -math.pi / 4, "LShoulderRoll": math.pi / 4},
    "camera_link": "MP_HEAD",
}


def test_the_robotis_op2_urdf_against_the_shipped_darwin_op2():
    """Where the shipped darwin_op2 and bit-bots' ROBOTIS OP URDF agree within 1 mm and 1 g,
    and, pinned to 0.5 mm and 0.5 g, where they do not (docs/bodies.md, "darwin_op2 and the
    ROBOTIS descriptions")."""
    doc = from_urdf(DATA / "darwin_op2.urdf", **OP2)
    ours = load_body("darwin_op2").params
    links, masses = doc["links"], doc["masses"]
    agree_m = {
        "shank_length_m": links["shank_length_m"],
        "thigh_length_m": links["thigh_length_m"],
        "upper_arm_length_m": links["upper_arm_length_m"],
        "upper_arm_offset_m": links["upper_arm_offset_m"],
    }
    for key, value in agree_m.items():
        assert abs(value - getattr(ours, key)) <= 1e-3, key
    # the torso frames differ (ROBOTIS's at the shoulder); the distances between axes agree
    hip_to_shoulder = links["hip_to_torso_frame_m"] + links["shoulder_above_torso_frame_m"]
    assert (
        abs(hip_to_shoulder - (ours.hip_to_torso_frame_m + ours.shoulder_above_torso_frame_m))
        <= 1e-3
    )
    shoulder_to_neck = links["neck_above_torso_frame_m"] - links["shoulder_above_torso_frame_m"]
    assert (
        abs(shoulder_to_neck - (ours.neck_above_torso_frame_m - ours.shoulder_above_torso_frame_m))
        <= 1e-3
    )
    for seg in ("foot", "shank", "thigh", "torso", "head", "upper_arm"):
        key = f"{seg}_mass_kg"
        assert abs(masses[key] - getattr(ours, key)) <= 1e-3, (key, masses[key])
    # the departures (URDF minus ours), each pinned: the foot box, and the gripper links
    departures = {
        "ankle_height_m": (links["ankle_height_m"] - ours.ankle_height_m, -0.0035),
        "forearm_length_m": (links["forearm_length_m"] - ours.forearm_length_m, 0.0029),
        "forearm_mass_kg": (masses["forearm_mass_kg"] - ours.forearm_mass_kg, 0.0600),
    }
    for key, (got, pinned) in departures.items():
        assert got == pytest.approx(pinned, abs=5e-4), (key, got)


# ROBOTIS's own OP2 description: ROBOTIS-GIT/ROBOTIS-OP2-Common, robotis_op2_description
# (the copy sm02/ROBOTIS-OP2-Common at 79287e263c929eee3f282a7e31cb90b05cf663d8). Its figures,
# transcribed: every joint's origin (robotis_op2.structure.{r,l}{leg,arm}.xacro and
# .head.xacro) and every link's mass and centre of mass (robotis_op2.inertia.xacro), with the
# default with_hand = false. Its collision shapes are meshes, which the import does not read,
# so the feet get the shipped foot's box and the forearm a point at the with_hand wrist axis
# (0.1285 m along the elbow link, 0.016 m across): the ankle height and the foot are not the
# description's figures and are not compared.
_PI = math.pi
_LEG = (-_PI * 0.9, _PI * 0.9)
_ARM = (-2.6179939, 2.6179939)
#: (joint, parent, child, xyz, rpy, limits or None for a fixed joint); every axis is z.
OP2_JOINTS = [
    (
        "r_hip_yaw",
        "body_link",
        "r_hip_yaw_link",
        (-0.005, -0.037, -0.09355),
        (0, 3.14159, 1.5707963),
        _LEG,
    ),
    ("r_hip_roll", "r_hip_yaw_link", "r_hip_roll_link", (0, 0, 0.028652), (-1.5707963, 0, 0), _LEG),
    (
        "r_hip_pitch",
        "r_hip_roll_link",
        "r_hip_pitch_link",
        (0, 0, 0),
        (1.5707963, 0, -1.5707963),
        _LEG,
    ),
    ("r_knee", "r_hip_pitch_link", "r_knee_link", (0.093, 0, 0), (0, 0, 0), _LEG),
    ("r_ank_pitch", "r_knee_link", "r_ank_pitch_link", (0.093, 0, 0), (3.14159, 0, 0), _LEG),
    ("r_ank_roll", "r_ank_pitch_link", "r_ank_roll_link", (0, 0, 0), (-1.5707963, 0, 0), _LEG),
    (
        "l_hip_yaw",
        "body_link",
        "l_hip_yaw_link",
        (-0.005, 0.037, -0.09355),
        (0, 3.14159, -1.5707963),
        _LEG,
    ),
    ("l_hip_roll", "l_hip_yaw_link", "l_hip_roll_link", (0, 0, 0.028652), (1.5707963, 0, 0), _LEG),
    (
        "l_hip_pitch",
        "l_hip_roll_link",
        "l_hip_pitch_link",
        (0, 0, 0),
        (1.5707963, 0, -1.5707963),
        _LEG,
    ),
    ("l_knee", "l_hip_pitch_link", "l_knee_link", (-0.093, 0, 0), (0, 0, 0), _LEG),
    ("l_ank_pitch", "l_knee_link", "l_ank_pitch_link", (-0.093, 0, 0), (3.14159, 0, 0), _LEG),
    ("l_ank_roll", "l_ank_pitch_link", "l_ank_roll_link", (0, 0, 0), (-1.5707963, 0, 0), _LEG),
    ("r_back", "body_link", "r_back_link", (0, -0.06035, 0), (1.5707963, 0, 0), None),
    ("r_sho_pitch", "r_back_link", "r_sho_pitch_link", (0, 0, 0), (0, 0, -1.5707963), _ARM),
    (
        "r_sho_roll",
        "r_sho_pitch_link",
        "r_sho_roll_link",
        (0.016, 0, 0.02165),
        (-1.5707963, _PI * 0.75, 0),
        _ARM,
    ),
    (
        "r_el",
        "r_sho_roll_link",
        "r_el_link",
        (-0.06, 0, 0.016),
        (-1.5707963, -_PI / 2, 0),
        (-1.635, 2.6179939),
    ),
    ("l_back", "body_link", "l_back_link", (0, 0.06035, 0), (-1.5707963, 0, 0), None),
    ("l_sho_pitch", "l_back_link", "l_sho_pitch_link", (0, 0, 0), (0, 0, -_PI / 2), _ARM),
    (
        "l_sho_roll",
        "l_sho_pitch_link",
        "l_sho_roll_link",
        (-0.016, 0, 0.02165),
        (1.5707963, _PI * 0.25, 0),
        _ARM,
    ),
    ("l_el", "l_sho_roll_link", "l_el_link", (-0.06, 0, -0.016), (_PI, _PI / 2, -_PI / 2), _ARM),
    ("head_pan", "body_link", "head_pan_link", (0, 0, 0.0235), (0, 0, 1.5707963), _ARM),
    (
        "head_tilt",
        "head_pan_link",
        "head_tilt_link",
        (0, 0, 0.02715),
        (-1.5707963, 0, 1.5707963),
        _ARM,
    ),
    ("cam", "head_tilt_link", "cam_link", (0, 0, 0.0235), (-_PI / 2, 0, -_PI / 2), None),
]
#: link: (mass kg, centre of mass in the link's frame)
OP2_INERTIA = {
    "body_link": (0.97559947, (0.003053, 0, -0.019268)),
    "r_hip_yaw_link": (0.197, (0, 0.00048, 0.018437)),
    "r_hip_roll_link": (0.11904336, (0.000079, -0.018242, 0.0138735)),
    "r_hip_pitch_link": (0.11904336, (0.062965, -0.000323, 0.000692)),
    "r_knee_link": (0.070309794, (0.053955, 0.006548, -0.000592)),
    "r_ank_pitch_link": (0.16710792, (-0.000214, -0.018536, -0.013873)),
    "r_ank_roll_link": (0.0794462, (0.025995, -0.009506, -0.000503)),
    "l_hip_yaw_link": (0.167, (0, 0.00048, 0.018437)),
    "l_hip_roll_link": (0.11904336, (0.000079, 0.018242, 0.013873)),
    "l_hip_pitch_link": (0.11904336, (-0.062965, -0.000323, 0.000692)),
    "l_knee_link": (0.070309794, (-0.053955, 0.006548, -0.000592)),
    "l_ank_pitch_link": (0.16710792, (-0.000214, -0.018536, 0.013873)),
    "l_ank_roll_link": (0.0794462, (-0.025995, -0.009506, -0.000503)),
    "r_back_link": (0.010, (0, 0, 0)),
    "r_sho_pitch_link": (0.025913024, (-0.013523, 0.010264, 0.001394)),
    "r_sho_roll_link": (0.16837715, (-0.036239, 0.000734, -0.00066)),
    "r_el_link": (0.059288504, (0, 0, 0)),
    "l_back_link": (0.010, (-0.0031158909, 0.020443695, -0.019663084)),
    "l_sho_pitch_link": (0.025913024, (-0.013522619, 0.01026405, 0.0013935747)),
    "l_sho_roll_link": (0.16837715, (-0.036239, 0.000734, 0.00066)),
    "l_el_link": (0.059288504, (0, 0, 0)),
    "head_pan_link": (0.024357719, (0.001424, -0.016567, -0.007128)),
    "head_tilt_link": (0.15804192, (0.000064, -0.018565, -0.007667)),
    "cam_link": (0.0, (0, 0, 0)),
}


def write_robotis_op2(path, p):
    """The ROBOTIS OP2 description's figures as a URDF: the feet boxed as `p`'s (HumanoidParams)
    foot, and a massless point link at each with_hand wrist axis."""
    foot_box = (
        (p.foot_thickness_m, 0.06, p.foot_length_m),  # the ankle roll link's x points down
        (p.ankle_height_m - p.foot_thickness_m / 2, 0, p.ankle_to_toe_m - p.foot_length_m / 2),
    )
    parts = []
    for link, (mass, com) in OP2_INERTIA.items():
        foot = link.endswith("ank_roll_link")
        parts.append(
            _link(link, mass, com, box=foot_box[0] if foot else None, box_at=foot_box[1])
            if mass
            else _link(link)
        )
    joints = OP2_JOINTS + [
        (f"{s}_wrist", f"{s}_el_link", f"{s}_wrist_link", (0.1285, y, 0), (0, 0, 0), None)
        for s, y in (("r", -0.016), ("l", 0.016))
    ]
    parts += [_link("r_wrist_link"), _link("l_wrist_link")]
    for name, parent, child, xyz, rpy, lim in joints:
        kind = "fixed" if lim is None else "revolute"
        limit = (
            f'<axis xyz="0 0 1"/><limit lower="{lim[0]}" upper="{lim[1]}" effort="2.8" velocity="5.6"/>'
            if lim
            else ""
        )
        parts.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>{limit}</joint>'
        )
    Path(path).write_text(f'<robot name="robotis_op2">{"".join(parts)}</robot>', encoding="utf-8")
    return path


def test_robotis_own_op2_description_gives_the_shipped_darwin_op2_within_1_mm_and_1_g(tmp_path):
    """The body built from ROBOTIS's OP2 figures equals the shipped darwin_op2: every length
    the figures give within 1 mm, every segment's mass within 1 g (docs/bodies.md)."""
    ours = load_body("darwin_op2").params
    # its zero pose holds the arms 45 deg out; this lowers them to hang in the side view
    doc = from_urdf(
        write_robotis_op2(tmp_path / "robotis_op2.urdf", ours),
        pose={"r_sho_roll": _PI / 4, "l_sho_roll": -_PI / 4},
        camera_link="cam_link",
    )
    links, masses = doc["links"], doc["masses"]
    for key in (
        "shank_length_m",
        "thigh_length_m",
        "upper_arm_length_m",
        "upper_arm_offset_m",
        "forearm_length_m",
    ):
        assert abs(links[key] - getattr(ours, key)) <= 1e-3, (key, links[key])
    # ROBOTIS's torso frame is at the shoulders: the distances between the axes are compared
    for got, want in (
        (
            links["hip_to_torso_frame_m"] + links["shoulder_above_torso_frame_m"],
            ours.hip_to_torso_frame_m + ours.shoulder_above_torso_frame_m,
        ),
        (
            links["neck_above_torso_frame_m"] - links["shoulder_above_torso_frame_m"],
            ours.neck_above_torso_frame_m - ours.shoulder_above_torso_frame_m,
        ),
    ):
        assert abs(got - want) <= 1e-3, (got, want)
    for seg in ("foot", "shank", "thigh", "torso", "head", "upper_arm", "forearm"):
        key = f"{seg}_mass_kg"
        assert abs(masses[key] - getattr(ours, key)) <= 1e-3, (key, masses[key])
    assert abs(masses["torso_com_m"] - ours.torso_com_m) <= 1e-3
    # cam_link's axes are not the side view's (its x is up): the head's centre of mass is
    # compared by its distance from the tilt axis, which no frame changes
    assert abs(math.hypot(*masses["head_com_m"]) - math.hypot(*ours.head_com_m)) <= 1e-3
