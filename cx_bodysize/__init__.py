"""cx_bodysize: an insect-inspired body-size learning model on Brian2.

The brain half of the project: the central complex as Brian2 networks of Izhikevich
neurons. ``robot_bridge`` is the body. See the README and ``docs/``.
"""

from cx_bodysize.geometry import parallax_angles, parallax_ratio
from cx_bodysize.neurons import IzhikevichParams, class_1, class_2, current_clamp
from cx_bodysize.pb import ParallaxEstimate, ParallaxNetwork, ParallaxParams

__all__ = [
    "IzhikevichParams",
    "ParallaxEstimate",
    "ParallaxNetwork",
    "ParallaxParams",
    "class_1",
    "class_2",
    "current_clamp",
    "parallax_angles",
    "parallax_ratio",
]
__version__ = "0.1.0"
