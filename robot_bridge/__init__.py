"""robot_bridge: the body - pymunk robots for cx_bodysize, in the side view (humanoids) and
the top view (a wheeled mobile manipulator, `mobile`).

The robot faces +x on the ground y = 0, in SI units. A robot is data: `bodies` builds it
from a description file (``darwin_op2``, the default, is one; `bodies.urdf` imports a
URDF). `CatchScene` is the entry point for
catch trials; `kinematics` (no pymunk), `darwin`, `camera`, `world` and `behaviours` are
its parts, `agent` is the brain acting in the task envs of `tasks`, `loop` closes a
scene with the brain, `arena` is the top view, `viz` draws it, and
`experiments` holds the catch and arena experiments (registered with cx_bodysize through
the entry-point group ``cx_bodysize.experiments``).

The public names are imported lazily, so that ``import robot_bridge.kinematics`` loads
neither pymunk nor Brian2.
"""

from __future__ import annotations

from cx_bodysize._lazy import lazy_names

_LAZY = {
    "BodySizeAgent": "robot_bridge.agent",
    "Body": "robot_bridge.bodies",
    "body_names": "robot_bridge.bodies",
    "load_body": "robot_bridge.bodies",
    "HumanoidParams": "robot_bridge.kinematics",
    "CatchEnv": "robot_bridge.tasks",
    "GapEnv": "robot_bridge.tasks",
    "ArenaParams": "robot_bridge.arena",
    "TopViewArena": "robot_bridge.arena",
    "BehaviourParams": "robot_bridge.behaviours",
    "CameraParams": "robot_bridge.camera",
    "Detection": "robot_bridge.camera",
    "PinholeCamera": "robot_bridge.camera",
    "DarwinOP": "robot_bridge.darwin",
    "RobotFellError": "robot_bridge.darwin",
    "DarwinOPParams": "robot_bridge.bodies",
    "Posture": "robot_bridge.kinematics",
    "CatchLoop": "robot_bridge.loop",
    "LoopParams": "robot_bridge.loop",
    "CatchScene": "robot_bridge.scene",
    "DriveByScene": "robot_bridge.mobile",
    "DriveMotion": "robot_bridge.drive",
    "MobileParams": "robot_bridge.drive",
    "ParallaxAcquisition": "robot_bridge.scene",
    "bench_attempt_catch": "robot_bridge.scene",
    "BallParams": "robot_bridge.world",
    "World": "robot_bridge.world",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())
