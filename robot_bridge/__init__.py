"""robot_bridge: the body - a pymunk side-view Darwin-OP for cx_bodysize.

The robot faces +x on the ground y = 0, in SI units. `CatchScene` is the entry point for
catch trials; `darwin`, `camera`, `world` and `behaviours` are its parts and `viz` draws it.
"""

from robot_bridge.behaviours import BehaviourParams
from robot_bridge.camera import CameraParams, Detection, PinholeCamera
from robot_bridge.darwin import DarwinOP, DarwinOPParams, Posture, RobotFellError
from robot_bridge.scene import CatchScene, ParallaxAcquisition, bench_attempt_catch
from robot_bridge.world import BallParams, World

__all__ = [
    "BallParams",
    "BehaviourParams",
    "CameraParams",
    "CatchScene",
    "DarwinOP",
    "DarwinOPParams",
    "Detection",
    "ParallaxAcquisition",
    "PinholeCamera",
    "Posture",
    "RobotFellError",
    "World",
    "bench_attempt_catch",
]
