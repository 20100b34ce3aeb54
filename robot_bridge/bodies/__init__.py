"""Bodies as data: a robot's side view built from a description file.

A body is a TOML file (docs/bodies.md walks through one): its links, masses, servos,
joint limits, camera, end effector and tool mount, the named postures of its motor
programs, and the list of motor programs it has. The brain never sees any of it: the
same network with the same Eq. 3 settings learns on every body.

- :func:`load_body` gives a :class:`Body` by name (a file of this folder: :func:`body_names`)
  or by path (any description file, or a run's ``config.toml`` that records one).
- :func:`check_programs` refuses a task a body cannot do, in one line, before any work.
- :func:`robot_bridge.bodies.urdf.from_urdf` builds a description from a URDF.

Two kinds of body exist: ``sagittal_humanoid``, the two-legged side view of
`robot_bridge.kinematics` (foot, shank, thigh, torso, head, upper arm, forearm; its scene
`robot_bridge.CatchScene`), and ``mobile_manipulator``, a wheeled base with a telescoping
arm in the top view (`robot_bridge.drive`; its scene `robot_bridge.mobile.DriveByScene`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomllib

from cx_bodysize.validation import ParamError, to_dict
from robot_bridge.camera import CameraParams
from robot_bridge.default_body import DEFAULT_BODY
from robot_bridge.drive import SIDE_BOXES, DriveMotion, MobileParams
from robot_bridge.kinematics import HumanoidParams, JointLimits, Leans, Postures
from robot_bridge.motion import BehaviourParams

__all__ = [
    "BODY_DIR",
    "DEFAULT_BODY",
    "KINDS",
    "PROGRAMS",
    "Body",
    "BodyError",
    "DarwinOPParams",
    "body_names",
    "check_programs",
    "default_body",
    "from_document",
    "load_body",
]

#: The folder of the shipped description files (package data).
BODY_DIR = Path(__file__).resolve().parent
#: The kinds of body the package can build.
KINDS = ("sagittal_humanoid", "mobile_manipulator")
#: The motor programs a body may have, and what each is (docs/bodies.md).
PROGRAMS = {
    "stand": "stand up (the stand posture)",
    "parallax": "the move that gives the parallax baseline E (the crouch)",
    "reach": "the arm's sweep along the ground",
    "walk": "a step forward",
    "drive": "a drive of the wheeled base (and the sidestep of an approach)",
    "step": "a stride across a gap",
    "pass": "a crouched pass under a lintel",
}

#: Description file sections -> the `HumanoidParams` fields each holds.
_SECTIONS = {
    "links": (
        "foot_length_m",
        "ankle_to_toe_m",
        "ankle_height_m",
        "foot_thickness_m",
        "shank_length_m",
        "thigh_length_m",
        "hip_to_torso_frame_m",
        "neck_above_torso_frame_m",
        "shoulder_above_torso_frame_m",
        "upper_arm_length_m",
        "upper_arm_offset_m",
        "forearm_length_m",
        "torso_depth_m",
        "limb_radius_m",
        "head_box_m",
        "foot_friction",
    ),
    "masses": (
        "foot_mass_kg",
        "shank_mass_kg",
        "thigh_mass_kg",
        "torso_mass_kg",
        "head_mass_kg",
        "upper_arm_mass_kg",
        "forearm_mass_kg",
        "torso_com_m",
        "head_com_m",
    ),
    "servos": (
        "servo_gain_per_s",
        "servo_max_speed_rad_s",
        "servo_max_torque_nm",
        "arm_max_torque_nm",
    ),
    "camera": ("camera_offset_m", "camera_height_m"),
    "end_effector": ("tool_radius_m", "tool_mass_kg"),
}
#: Keys of a section that are not `HumanoidParams` fields, and the values this kind allows.
_MOUNTS = {
    "camera": {"link": ("head",)},
    "end_effector": {"link": ("forearm",), "tool_attach": ("forearm_tip",)},
}
#: The sections of a ``mobile_manipulator`` description -> the `MobileParams` fields.
_MOBILE_SECTIONS = {
    "base": ("base_front_m", "base_back_m", "base_half_width_m", "base_mass_kg"),
    "camera": ("camera_x_m", "camera_y_m", "camera_height_m"),
    "arm": (
        "arm_x_m",
        "arm_root_y_m",
        "arm_travel_m",
        "arm_mass_kg",
        "gripper_length_m",
        "gripper_width_m",
    ),
    "end_effector": ("tool_radius_m",),
    "joints": ("pan_limits_rad",),
}
#: The optional section of a ``mobile_manipulator`` description: its side view (the opening).
_MOBILE_SIDE_VIEW = (*SIDE_BOXES, "side_camera_m")
_MOBILE_MOUNTS = {
    "camera": {"link": ("head",)},
    "end_effector": {"link": ("gripper",), "tool_attach": ("fingertips",)},
}
_TOP = ("name", "title", "kind", "sources", "programs")
_CAMERA_FIELDS = tuple(f.name for f in dataclasses.fields(CameraParams))
#: Largest description file read (a description is a few kB).
MAX_FILE_BYTES = 1 << 20


class BodyError(ValueError):
    """A body that cannot be built or cannot do a task; the message names the file, the
    field and the value."""


@dataclass(frozen=True)
class Body:
    """A robot body built from its description.

    Attributes
    ----------
    name : str
        Its registry name (``darwin_op2``).
    title : str
        A human name (``ROBOTIS Darwin-OP2``).
    kind : str
        One of `KINDS`.
    programs : tuple of str
        The motor programs it has (keys of `PROGRAMS`).
    sources : tuple of str
        Where its figures come from.
    params : HumanoidParams or MobileParams
        Its geometry, masses, servos, limits and postures (no tool: a scene sets
        ``tool_length_m``); a `MobileParams` for a ``mobile_manipulator``.
    camera : CameraParams
        Its camera's resolution and field of view.
    behaviour : BehaviourParams or DriveMotion
        The timing and sizes of its motor programs (``[motion]``).
    source : str
        The file it was read from (``""`` if built in memory).
    """

    name: str
    title: str
    kind: str
    programs: tuple[str, ...]
    sources: tuple[str, ...]
    params: HumanoidParams | MobileParams
    camera: CameraParams
    behaviour: BehaviourParams | DriveMotion
    source: str = ""

    def has(self, program: str) -> bool:
        """Whether the body has the motor program ``program``."""
        return program in self.programs

    def document(self) -> dict[str, Any]:
        """The description as plain data (the TOML document :func:`from_document` reads)."""
        p = to_dict(dataclasses.replace(self.params, tool_length_m=0.0))
        doc: dict[str, Any] = {
            "name": self.name,
            "title": self.title,
            "kind": self.kind,
            "sources": list(self.sources),
            "programs": list(self.programs),
        }
        mobile = self.kind == "mobile_manipulator"
        sections, all_mounts = (
            (_MOBILE_SECTIONS, _MOBILE_MOUNTS) if mobile else (_SECTIONS, _MOUNTS)
        )
        for section, keys in sections.items():
            mounts = {key: allowed[0] for key, allowed in all_mounts.get(section, {}).items()}
            doc[section] = mounts | {key: p[key] for key in keys}
        camera = to_dict(self.camera)
        if not camera.get("quantise", False):
            # off, the default: left out, so that a description reads as it did before the
            # setting existed (a run's recorded [body] is then the same)
            camera.pop("quantise", None)
        doc["camera"] |= camera
        if not mobile:
            doc["joints"] = p["limits"]
        if mobile and self.params.has_side_view:
            doc["side_view"] = {key: p[key] for key in _MOBILE_SIDE_VIEW}
        doc["motion"] = to_dict(self.behaviour)
        if not mobile:
            doc["postures"] = p["postures"]
        return doc


def body_names() -> list[str]:
    """The names of the shipped bodies (the description files of `BODY_DIR`)."""
    return sorted(p.stem for p in BODY_DIR.glob("*.toml"))


def _fail(where: str, message: str) -> BodyError:
    return BodyError(f"{where}: {message}")


def _table(doc: Mapping, key: str, where: str) -> Mapping:
    value = doc.get(key)
    if not isinstance(value, Mapping):
        raise _fail(
            where,
            f"missing the [{key}] table"
            if value is None
            else f"{key} must be a table, got {value!r}",
        )
    return value


def _keys(table: Mapping, allowed, required, where: str, section: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise _fail(
            where,
            f"unknown key {section}.{unknown[0]} = {table[unknown[0]]!r}; "
            f"[{section}] holds {', '.join(allowed)}",
        )
    missing = [k for k in required if k not in table]
    if missing:
        raise _fail(where, f"missing {section}.{missing[0]} (the [{section}] table must give it)")


def _build(cls, table: Mapping, where: str, section: str):
    try:
        return cls(**table)
    except (ParamError, TypeError) as exc:
        raise _fail(where, f"[{section}] {exc}") from None


def _section_of(field: str) -> str | None:
    """The description section that holds the `HumanoidParams` field (None: no one
    section, a rule across fields)."""
    return next((section for section, keys in _SECTIONS.items() if field in keys), None)


def from_document(doc: Mapping[str, Any], *, source: str = "") -> Body:
    """Build a :class:`Body` from a description's plain data (a TOML document).

    Every problem is one `BodyError` naming ``source``, the field and the value: a missing
    or unknown field, a wrong type, a zero or negative length or mass, joint limits that
    put a named posture out of reach, a camera that cannot see the floor ahead, an unknown
    motor program.
    """
    where = source or "<body description>"
    if not isinstance(doc, Mapping):
        raise _fail(where, f"a body description is a table, got {type(doc).__name__}")
    mobile = doc.get("kind") == "mobile_manipulator"
    sections = (
        (*_MOBILE_SECTIONS, "motion") if mobile else (*_SECTIONS, "joints", "motion", "postures")
    )
    optional = ("side_view",) if mobile else ()
    _keys(doc, (*_TOP, *sections, *optional), (*_TOP, *sections), where, "body")
    for key in ("name", "title", "kind"):
        if not isinstance(doc[key], str) or not doc[key]:
            raise _fail(where, f"{key} must be a non-empty string, got {doc[key]!r}")
    name = doc["name"]
    if not name.replace("_", "").isalnum() or not name.isascii():
        raise _fail(where, f"name must be letters, digits and _, got {name!r}")
    if doc["kind"] not in KINDS:
        raise _fail(where, f"kind must be one of {list(KINDS)}, got {doc['kind']!r}")
    for key in ("sources", "programs"):
        value = doc[key]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise _fail(where, f"{key} must be a list of strings, got {value!r}")
    unknown = [p for p in doc["programs"] if p not in PROGRAMS]
    if unknown:
        raise _fail(
            where,
            f"programs: unknown program {unknown[0]!r}; the programs are {', '.join(PROGRAMS)}",
        )
    for needed in ("stand", "parallax"):
        if needed not in doc["programs"]:
            raise _fail(
                where,
                f"programs must include {needed!r} ({PROGRAMS[needed]}), got {doc['programs']!r}",
            )
    if mobile:
        return _mobile(doc, where, source)
    fields = _sections(doc, _SECTIONS, _MOUNTS, doc["kind"], where)
    joints = _table(doc, "joints", where)
    _keys(
        joints,
        [f.name for f in dataclasses.fields(JointLimits)],
        [f.name for f in dataclasses.fields(JointLimits)],
        where,
        "joints",
    )
    limits = _build(JointLimits, joints, where, "joints")
    postures_doc = _table(doc, "postures", where)
    names = [f.name for f in dataclasses.fields(Postures)]
    _keys(postures_doc, names, names, where, "postures")
    leans_keys = [f.name for f in dataclasses.fields(Leans)]
    postures = {}
    for pname in names:
        table = _table(postures_doc, pname, where)
        _keys(table, leans_keys, leans_keys[:-1], where, f"postures.{pname}")
        postures[pname] = _build(Leans, table, where, f"postures.{pname}")
    camera = _camera(doc, where)
    try:
        params = HumanoidParams(**fields, limits=limits, postures=Postures(**postures))
    except (ParamError, TypeError) as exc:
        message = str(exc)
        section = _section_of(message.split(" ", 1)[0].partition(".")[2])
        raise _fail(where, f"[{section}] {message}" if section else message) from None
    _check_camera(params, camera, where)
    motion = _table(doc, "motion", where)
    names = [f.name for f in dataclasses.fields(BehaviourParams)]
    _keys(motion, names, names, where, "motion")
    behaviour = _build(BehaviourParams, motion, where, "motion")
    return _body(doc, params, camera, behaviour, source)


def _sections(doc: Mapping, sections, all_mounts, kind: str, where: str) -> dict[str, Any]:
    """The fields of ``sections`` (section -> field names), their mounts checked."""
    fields: dict[str, Any] = {}
    for section, keys in sections.items():
        table = _table(doc, section, where)
        mounts = all_mounts.get(section, {})
        extra = _CAMERA_FIELDS if section == "camera" else ()
        _keys(table, (*mounts, *keys, *extra), (*mounts, *keys), where, section)
        for key, allowed in mounts.items():
            if table[key] not in allowed:
                raise _fail(
                    where,
                    f"{section}.{key} must be {' or '.join(map(repr, allowed))} for a "
                    f"{kind} body, got {table[key]!r}",
                )
        fields.update({k: table[k] for k in keys})
    return fields


def _camera(doc: Mapping, where: str) -> CameraParams:
    table = _table(doc, "camera", where)
    return _build(
        CameraParams, {k: table[k] for k in _CAMERA_FIELDS if k in table}, where, "camera"
    )


def _body(doc: Mapping, params, camera: CameraParams, behaviour, source: str) -> Body:
    return Body(
        name=doc["name"],
        title=doc["title"],
        kind=doc["kind"],
        programs=tuple(doc["programs"]),
        sources=tuple(doc["sources"]),
        params=params,
        camera=camera,
        behaviour=behaviour,
        source=source,
    )


def _mobile(doc: Mapping, where: str, source: str) -> Body:
    """The `Body` of a ``mobile_manipulator`` description (after the common checks)."""
    fields = _sections(doc, _MOBILE_SECTIONS, _MOBILE_MOUNTS, doc["kind"], where)
    if "side_view" in doc:
        table = _table(doc, "side_view", where)
        _keys(table, _MOBILE_SIDE_VIEW, _MOBILE_SIDE_VIEW, where, "side_view")
        fields.update(table)
    camera = _camera(doc, where)
    try:
        params = MobileParams(**fields)
    except (ParamError, TypeError) as exc:
        message = str(exc)
        field = message.split(" ", 1)[0].partition(".")[2]
        section = next(
            (
                s
                for s, keys in (*_MOBILE_SECTIONS.items(), ("side_view", _MOBILE_SIDE_VIEW))
                if field in keys
            ),
            "side_view" if "side-view" in message else None,
        )
        raise _fail(where, f"[{section}] {message}" if section else message) from None
    motion = _table(doc, "motion", where)
    names = [f.name for f in dataclasses.fields(DriveMotion)]
    _keys(motion, names, names, where, "motion")
    behaviour = _build(DriveMotion, motion, where, "motion")
    return _body(doc, params, camera, behaviour, source)


def _check_camera(params: HumanoidParams, camera: CameraParams, where: str) -> None:
    """The standing camera must see the floor ahead: its lowest ray, with the head pitched
    as far down as the neck allows, must point below the horizontal."""
    stand = params.postures.stand
    lowest_pitch = min(
        math.radians(stand.head_pitch_deg), params.limits.neck[0] - math.radians(stand.torso_deg)
    )
    lowest_ray = lowest_pitch - math.radians(camera.vfov_deg) / 2
    if lowest_ray >= 0:
        raise _fail(
            where,
            f"camera cannot see the floor ahead: with postures.stand.head_pitch_deg = "
            f"{stand.head_pitch_deg!r}, joints.neck = {list(params.limits.neck)!r} and "
            f"camera.vfov_deg = {camera.vfov_deg!r} its lowest ray points "
            f"{math.degrees(lowest_ray):.1f} deg above the horizontal",
        )


def _read(path: Path) -> dict:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise BodyError(f"{path}: cannot read this body description ({exc.strerror})") from None
    if not path.is_file():
        raise BodyError(f"{path}: a body description must be a regular file")
    if size > MAX_FILE_BYTES:
        raise BodyError(f"{path}: {size:,} bytes; a body description is at most {MAX_FILE_BYTES:,}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BodyError(f"{path}: not a TOML body description ({exc})") from None


def load_body(spec: str | os.PathLike | Body = DEFAULT_BODY) -> Body:
    """The body ``spec``: a shipped name (:func:`body_names`), a description file's path,
    or a run's ``config.toml`` whose ``[body]`` table records the body it ran with.

    Raises
    ------
    BodyError
        An unknown name (listing the known ones), or a description that is wrong in any
        way (naming the file, the field and the value).
    """
    if isinstance(spec, Body):
        return spec
    if isinstance(spec, str) and spec in body_names():
        return _load_file(str(BODY_DIR / f"{spec}.toml"))
    text = os.fspath(spec)
    if not isinstance(text, str) or not text:
        raise BodyError(f"body must be a name or a path, got {spec!r}")
    if not (text.endswith(".toml") or os.sep in text or "/" in text):
        raise BodyError(
            f"unknown body {text!r}; the bodies are {', '.join(body_names())} (or give a description file's path)"
        )
    return _load_file(str(Path(text).resolve()))


@functools.lru_cache(maxsize=32)
def _load_cached(path: str, mtime_ns: int, size: int) -> Body:
    doc = _read(Path(path))
    if "experiment" in doc and "config" in doc:  # a run's config.toml: its [body] table
        if "body" not in doc:
            raise BodyError(f"{path}: this run's config.toml records no [body] table")
        doc = doc["body"]
    return from_document(doc, source=path)


def _load_file(path: str) -> Body:
    try:
        st = os.stat(path)
    except OSError as exc:
        raise BodyError(f"{path}: cannot read this body description ({exc.strerror})") from None
    return _load_cached(path, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=1)
def _default() -> Body:
    return load_body(DEFAULT_BODY)


def default_body() -> Body:
    """The default body, ``darwin_op2`` (read once per process)."""
    return _default()


def DarwinOPParams(**changes) -> HumanoidParams:  # noqa: N802 - the old class's name
    """The default body's (``darwin_op2``'s) `HumanoidParams`, with ``changes`` (fields).

    The numbers are its description file's, ``robot_bridge/bodies/darwin_op2.toml``;
    ``DarwinOPParams(tool_length_m=0.12)`` is that body with the paper's tool.
    """
    base = default_body().params
    return dataclasses.replace(base, **changes) if changes else base


def check_programs(body: Body, task: str, needs) -> None:
    """Refuse, in one line, a task whose motor programs ``needs`` the body lacks.

    >>> check_programs(body, "gap crossing", ("parallax", "step"))  # doctest: +SKIP
    BodyError: gap crossing needs a step program; body hello_robot_stretch has none
    """
    for program in needs:
        # "walk|drive": one of them (an approach)
        options = program.split("|")
        if not any(body.has(p) for p in options):
            raise BodyError(
                f"{task} needs a {' or '.join(options)} program; body {body.name} has none"
            )


def __getattr__(name: str) -> Body:
    """A shipped body by its name, as an attribute: ``robot_bridge.bodies.darwin_op2``."""
    if not name.startswith("_") and name in body_names():
        return load_body(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
