"""The description of a wheeled mobile manipulator in the top view (`MobileParams`) and its
motor programs' sizes (`DriveMotion`): a body of kind ``mobile_manipulator``
(``robot_bridge/bodies/hello_robot_stretch.toml``). Pure data: no pymunk; the scene is
`robot_bridge.mobile.DriveByScene`.

The frame is the base's, seen from above: x forward (the direction of travel), y to the
left, the origin between the drive wheels. The arm telescopes to the right (towards -y),
across the direction of travel; why the top view is this body's plane is in
docs/bodies.md ("Hello Robot Stretch").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cx_bodysize.validation import Validated, param

__all__ = ["DriveMotion", "MobileParams"]


#: The side view's boxes (`MobileParams`), in the order they are built.
SIDE_BOXES = ("side_base_m", "side_mast_m", "side_lift_m", "side_head_m")


@dataclass(frozen=True)
class MobileParams(Validated):
    """The geometry of a mobile manipulator in the top view, in the base's frame.

    No field but ``tool_length_m`` has a default: a body's description file gives every one
    (``hello_robot_stretch.toml`` is Stretch's), so no robot's figures are typed here to
    drift from it.

    Parameters
    ----------
    base_front_m, base_back_m : float, m, > 0
        The base's front edge ahead of, and its back edge behind, the wheel axis.
    base_half_width_m : float, m, > 0
        Half the base's width (its sides at y = +-base_half_width_m).
    base_mass_kg : float, kg, > 0
        The base's mass (recorded: the base is position-controlled, see docs/bodies.md).
    camera_x_m, camera_y_m : float, m
        The camera's position in the top view (at zero pan).
    camera_height_m : float, m, > 0
        The camera's height above the target's centre (sets the target's image size).
    pan_limits_rad : tuple of float, rad
        The head pan's range (0 looks ahead, negative to the right).
    arm_x_m : float, m
        The line along which the gripper moves (x of the wrist's yaw axis).
    arm_root_y_m : float, m, < 0
        The wrist's yaw axis with the arm retracted (y, to the right of the base).
    arm_travel_m : float, m, > 0
        The telescope's full extension (four stages of 0.13 m on Stretch).
    arm_mass_kg : float, kg, > 0
        The telescope's stages and wrist (recorded: the arm is position-controlled).
    gripper_length_m : float, m, > 0
        From the wrist's yaw axis to the fingertips, the gripper straight out.
    gripper_width_m : float, m, > 0
        The closed fingers' width across the arm.
    tool_length_m : float, m, in [0, 0.5]
        A stick held in the gripper, straight out (0.12 the paper's tool; a scene sets it).
    tool_radius_m : float, m, > 0
        The stick's radius.
    side_base_m, side_mast_m, side_lift_m, side_head_m : tuple of 4 float, m
        The body in the side view (x forward from the wheel axis, z up), for the opening
        (`robot_bridge.mobile_opening`): each part's box ``(x_back, x_front, z_bottom,
        z_top)``; all empty (the default) for a body without a side view.
    side_camera_m : tuple of 2 float, m
        The camera in the side view, ``(x, z)``; empty with the boxes.
    """

    base_front_m: float = param(gt=0)  # m
    base_back_m: float = param(gt=0)  # m
    base_half_width_m: float = param(gt=0)  # m
    base_mass_kg: float = param(gt=0)  # kg
    camera_x_m: float = param()  # m
    camera_y_m: float = param()  # m
    camera_height_m: float = param(gt=0)  # m
    pan_limits_rad: tuple[float, float] = param(increasing=True, min_items=2)
    arm_x_m: float = param()  # m
    arm_root_y_m: float = param(lt=0)  # m
    arm_travel_m: float = param(gt=0)  # m
    arm_mass_kg: float = param(gt=0)  # kg
    gripper_length_m: float = param(gt=0)  # m
    gripper_width_m: float = param(gt=0)  # m
    tool_radius_m: float = param(gt=0)  # m
    tool_length_m: float = param(0.0, ge=0, le=0.5)  # m
    side_base_m: tuple[float, ...] = param(())  # m
    side_mast_m: tuple[float, ...] = param(())  # m
    side_lift_m: tuple[float, ...] = param(())  # m
    side_head_m: tuple[float, ...] = param(())  # m
    side_camera_m: tuple[float, ...] = param(())  # m

    def _check(self) -> None:
        self._check_side_view()
        if len(self.pan_limits_rad) != 2:
            raise self.fail(f"needs pan_limits_rad = [low, high], got {self.pan_limits_rad!r}")
        if -self.arm_root_y_m <= self.base_half_width_m - self.gripper_length_m:
            raise self.fail(
                "needs the retracted gripper outside the base: arm_root_y_m + gripper_length_m "
                f"beyond -base_half_width_m, got arm_root_y_m={self.arm_root_y_m!r}, "
                f"gripper_length_m={self.gripper_length_m!r}, "
                f"base_half_width_m={self.base_half_width_m!r}"
            )

    @property
    def has_side_view(self) -> bool:
        """Whether the body is drawn in the side view too (the opening needs it)."""
        return bool(self.side_camera_m)

    def _check_side_view(self) -> None:
        boxes = {k: getattr(self, k) for k in SIDE_BOXES}
        given = [k for k in (*SIDE_BOXES, "side_camera_m") if getattr(self, k)]
        if not given:
            return
        missing = [k for k in (*SIDE_BOXES, "side_camera_m") if not getattr(self, k)]
        if missing:
            raise self.fail(f"needs every side-view field or none; {missing[0]} is missing")
        for key, box in boxes.items():
            if len(box) != 4 or not (box[0] < box[1] and 0 <= box[2] < box[3]):
                raise self.fail(
                    f"needs the side-view box {key} = [x_back, x_front, z_bottom, z_top] with "
                    "x_back < x_front "
                    f"and 0 <= z_bottom < z_top, got {list(box)!r}"
                )
        if len(self.side_camera_m) != 2 or not self.side_camera_m[1] > 0:
            raise self.fail(
                "needs the side-view camera side_camera_m = [x, z] with z > 0, got "
                f"{list(self.side_camera_m)!r}"
            )

    @property
    def tip_retracted_y_m(self) -> float:
        """The fingertips with the arm retracted, y (m): where a ball's distance is
        measured from (a tool reaches beyond them)."""
        return self.arm_root_y_m - self.gripper_length_m

    @property
    def arm_length_m(self) -> float:
        """The farthest the fingertips (or the tool's tip) reach from the retracted
        fingertips, the arm straight out: the travel plus the tool (m)."""
        return self.arm_travel_m + self.tool_length_m


@dataclass(frozen=True)
class DriveMotion(Validated):
    """The sizes and speeds of a mobile manipulator's motor programs (``[motion]``).

    No field has a default: a body's description file gives every one
    (``robot_bridge/bodies/hello_robot_stretch.toml`` is Stretch's), so no robot's figures are
    typed here to drift from it.

    Parameters
    ----------
    drive_speed_m_s : float, m/s, > 0
        The base's speed while it drives.
    turn_speed_rad_s : float, rad/s, > 0
        The base's turn rate in place.
    arm_speed_m_s : float, m/s, > 0
        The telescope's speed out and in.
    frame_rate_hz : float, Hz, > 0
        Camera frames per second (the visual servo looks once a frame).
    settle_s : float, s, >= 0
        Time to hold still before the camera takes a view of a parallax acquisition.
    step_length_m : float, m, > 0
        One step of an approach: a sidestep towards the target (turn, drive, turn back).
    parallax_drive_m : float, m, > 0
        The drive past the target between the two views: the baseline E.
    acquire_bearing_deg : float, deg, in (0, 90)
        The first view is taken where the target's bearing from the direction of travel
        reaches this angle (the robot drives or backs up to it).
    place_bearing_deg : float, deg, in (0, acquire_bearing_deg)
        A new target appears ahead at this bearing.
    heading_noise_deg : float, deg, >= 0
        Standard deviation of the heading's error after a turn of a sidestep.
    """

    drive_speed_m_s: float = param(gt=0)  # m/s
    turn_speed_rad_s: float = param(gt=0)  # rad/s
    arm_speed_m_s: float = param(gt=0)  # m/s
    frame_rate_hz: float = param(gt=0)  # Hz
    settle_s: float = param(ge=0)  # s
    step_length_m: float = param(gt=0)  # m
    parallax_drive_m: float = param(gt=0, le=2.0)  # m
    acquire_bearing_deg: float = param(gt=0, lt=90)  # deg
    place_bearing_deg: float = param(gt=0, lt=90)  # deg
    heading_noise_deg: float = param(ge=0, le=10)  # deg

    def _check(self) -> None:
        if self.place_bearing_deg >= self.acquire_bearing_deg:
            raise self.fail(
                "needs place_bearing_deg < acquire_bearing_deg (a new target appears ahead of "
                f"the first view), got place_bearing_deg={self.place_bearing_deg!r}, "
                f"acquire_bearing_deg={self.acquire_bearing_deg!r}"
            )

    @property
    def acquire_bearing_rad(self) -> float:
        """`acquire_bearing_deg` in rad."""
        return math.radians(self.acquire_bearing_deg)
