"""The default body's figures, read from its description file without building the body.

The parameter classes whose defaults are a body's (`robot_bridge.camera.CameraParams`,
`robot_bridge.motion.BehaviourParams`) take them from here, so that
``robot_bridge/bodies/darwin_op2.toml`` is the one place where Darwin-OP2's camera and
motion figures are written. This module imports nothing of the package, so the classes can
use it without an import cycle (`robot_bridge.bodies` imports both classes).
"""

from __future__ import annotations

import functools
from pathlib import Path

import tomllib

__all__ = ["DEFAULT_BODY", "DEFAULT_BODY_FILE", "default_figures"]

#: The body every robot config has unless it names another.
DEFAULT_BODY = "darwin_op2"
#: Its description file (package data).
DEFAULT_BODY_FILE = Path(__file__).resolve().parent / "bodies" / f"{DEFAULT_BODY}.toml"


@functools.cache
def _document() -> dict:
    with DEFAULT_BODY_FILE.open("rb") as f:
        return tomllib.load(f)


def default_figures(section: str, fields) -> dict:
    """The default body's values of ``fields`` in its ``[section]`` (a fresh dict).

    Raises ``KeyError`` naming the file, the section and the field if one is missing, so a
    damaged package fails at import, not with a quiet default.
    """
    table = _document().get(section, {})
    missing = [f for f in fields if f not in table]
    if missing:
        raise KeyError(f"{DEFAULT_BODY_FILE}: [{section}] has no {', '.join(missing)}")
    return {f: table[f] for f in fields}
