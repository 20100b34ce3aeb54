"""The timing and sizes of a body's motor programs (`BehaviourParams`): part of its
description (``[motion]`` in ``robot_bridge/bodies/*.toml``), used by
`robot_bridge.behaviours`. Pure data: no pymunk."""

from __future__ import annotations

from dataclasses import dataclass

from cx_bodysize.validation import Validated, param
from robot_bridge.default_body import default_figures

__all__ = ["BehaviourParams"]

_FIELDS = (
    "step_length_m",
    "step_duration_s",
    "posture_time_s",
    "settle_s",
    "look_time_s",
    "look_iterations",
    "reach_fold_s",
    "reach_descend_s",
    "reach_sweep_s",
    "reach_lift_s",
    "reach_lean_s",
    "reach_arm_s",
    "tip_clearance_m",
    "tip_hover_m",
)
#: The default body's motion (``darwin_op2.toml``'s ``[motion]``): the class defaults.
_DEFAULT = default_figures("motion", _FIELDS)


@dataclass(frozen=True)
class BehaviourParams(Validated):
    """Timing and sizes of the motor programs; the defaults are the default body's.

    Each field's default is read from ``robot_bridge/bodies/darwin_op2.toml`` (its
    ``[motion]``), the one place Darwin-OP2's figures quoted below are written.

    Parameters
    ----------
    step_length_m : float, m, > 0
        Mean forward step (Darwin-OP walks with 20-30 mm steps).
    step_duration_s : float, s, > 0
        Duration of one step (gait period 600 ms per two steps).
    posture_time_s : float, s, > 0
        Time to change between stand and crouch.
    settle_s : float, s, >= 0
        Time to hold still after a posture change before the camera looks.
    look_time_s : float, s, > 0
        Time to turn the head towards the ball in one tracking iteration.
    look_iterations : int, >= 1
        Head-tracking iterations of `look`.
    reach_fold_s : float, s, > 0
        Rising to the near posture while the tip is brought above the toes.
    reach_descend_s : float, s, > 0
        Lowering the tip to the ground at the toes.
    reach_sweep_s : float, s, > 0
        Sweep of the tip outwards along the ground, while squatting and leaning forward,
        to the straight arm.
    reach_lift_s : float, s, > 0
        Lifting the tip off the ground at the far end.
    reach_lean_s : float, s, > 0
        Leaning back from the reach posture to the crouch, the arm raised.
    reach_arm_s : float, s, > 0
        Lowering the arm to its crouch position at the end.
    tip_clearance_m : float, m, >= 0
        Height above the ground of the hand or tool tip during the sweep.
    tip_hover_m : float, m, > tip_clearance_m
        Height of the tip above the toes before it descends; it must clear the top of a
        ball (7 cm for the 3.5 cm ball) by the tip's radius.
    """

    step_length_m: float = param(_DEFAULT["step_length_m"], gt=0)  # m
    step_duration_s: float = param(_DEFAULT["step_duration_s"], gt=0)  # s
    posture_time_s: float = param(_DEFAULT["posture_time_s"], gt=0)  # s
    settle_s: float = param(_DEFAULT["settle_s"], ge=0)  # s
    look_time_s: float = param(_DEFAULT["look_time_s"], gt=0)  # s
    look_iterations: int = param(_DEFAULT["look_iterations"], ge=1)
    reach_fold_s: float = param(_DEFAULT["reach_fold_s"], gt=0)  # s
    reach_descend_s: float = param(_DEFAULT["reach_descend_s"], gt=0)  # s
    reach_sweep_s: float = param(_DEFAULT["reach_sweep_s"], gt=0)  # s
    reach_lift_s: float = param(_DEFAULT["reach_lift_s"], gt=0)  # s
    reach_lean_s: float = param(_DEFAULT["reach_lean_s"], gt=0)  # s
    reach_arm_s: float = param(_DEFAULT["reach_arm_s"], gt=0)  # s
    tip_clearance_m: float = param(_DEFAULT["tip_clearance_m"], ge=0)  # m
    tip_hover_m: float = param(_DEFAULT["tip_hover_m"], gt=0)  # m

    def _check(self) -> None:
        if self.tip_hover_m <= self.tip_clearance_m:
            raise self.fail(
                "needs tip_hover_m > tip_clearance_m, got "
                f"tip_hover_m={self.tip_hover_m!r}, tip_clearance_m={self.tip_clearance_m!r}"
            )
