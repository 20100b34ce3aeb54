"""The robot's physics steps in C: the servo loop and the ball's rolling, between pymunk steps.

A catch experiment takes hundreds of thousands of physics steps of 2 ms. pymunk's step
itself is a call into Chipmunk; what made the closed loop slow was the Python around it:
six servos' position loops (`darwin._Servo.update`), pymunk's own bookkeeping and the
ball's rolling resistance (`world.World.damp_ball`) at every step (``benchmarks/bench.py``:
``catch_experiment_s`` against ``catch_experiment_python_steps_s``). :class:`Stepper` runs
the same arithmetic in a small C function that calls Chipmunk's functions through the
pointers pymunk holds:

- each servo: ``speed = gain * (target - (angle_child - angle_parent))``, limited to
  ``[-max_speed, max_speed]``, the motor's rate set to ``-speed`` (as `_Servo.update`);
- ``cpSpaceStep(space, dt)`` (as ``pymunk.Space.step`` without callbacks, which nothing
  here registers);
- the ball, while it rests on the ground and moves: its velocity and spin times
  ``exp(-rolling_decay * dt)`` (as `World.damp_ball`; the factor is computed in Python);
- for a walk, before each step, every body of the robot moved by the same distance along x
  (as `darwin.DarwinOP.translate`, through ``cpBodyGetPosition``/``cpBodySetPosition`` as
  pymunk's ``Body.position`` does).

:class:`ArmStepper` does the same for a wheeled body's telescoping arm, the loop of
`robot_bridge.mobile.DriveByScene._extend` (``cx_extend``): at each step the kinematic arm's
velocity ``(v sin h, -v cos h)`` with ``v = sign * min(speed * dt, |target - extension|) /
dt``, ``cpSpaceStep``, the extension moved by ``sign * step``, the ball's velocity and spin
times ``exp(-rolling_decay * dt)`` (at every step, as the Python loop does) and the clock
advanced by ``dt``, while ``|target - extension| > 1e-12`` and at most the steps the scene
allows (``mobile._arm_step_limit``).

The operations are those of the Python code, in the same order, in double precision with
no fused multiply-adds, so a scene steps to the same state bit for bit
(``tests/test_stepper.py`` compares whole catch trials). The C source is compiled once per
machine into the cache (``$CX_BODYSIZE_CACHE_DIR``, next to the compiled networks), with
the library's sha256 in its manifest: a library is loaded only if it has that sha256
(checked once per process, before it is loaded; a damaged one crashed the process), and a
damaged one is moved aside and compiled again, saying so in one line. A fatal signal
during a step is said in one line and recorded by the library's crash handler; the next
process compiles that build again, once, and steps in Python if the new one crashes too
(:mod:`cx_bodysize.engine.crashes`). Where it cannot be
compiled (no C compiler), or a scene has observers, a world of its own or a space with
pending callbacks, the scene steps in Python as before. ``CX_BODYSIZE_FAST_STEP=0`` turns
the compiled steps off.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pymunk
from pymunk._chipmunk import ffi, lib

from cx_bodysize.engine import crashes

__all__ = ["ArmStepper", "Stepper", "fast_step_enabled", "library"]

_log = logging.getLogger(__name__)

_STEP_SOURCE = r"""
typedef struct { double x, y; } cx_vect;
typedef struct {
    double (*body_angle)(const void *);
    void (*motor_set_rate)(void *, double);
    void (*space_step)(void *, double);
    cx_vect (*body_position)(const void *);
    cx_vect (*body_velocity)(const void *);
    void (*body_set_velocity)(void *, cx_vect);
    double (*body_angular_velocity)(const void *);
    void (*body_set_angular_velocity)(void *, double);
    void (*body_set_position)(void *, cx_vect);
} cx_api;

/* n_steps physics steps; targets has target_rows rows of n_servos (row i for step i, the
   last row held after). ball may be 0 (nothing rolls). Before each step, the n_shift bodies
   of shift are moved by shift_dx along x (the quasi-static walk). */
void cx_step(const cx_api *api, void *space, double dt, long n_steps, int n_servos,
             void **children, void **parents, void **motors, const double *gain,
             const double *max_speed, const double *targets, long target_rows, void *ball,
             double ball_ground_y, double ball_factor, void **shift, int n_shift,
             double shift_dx)
{
    CX_CALL_BEGIN;
    for (long i = 0; i < n_steps; i++) {
        for (int k = 0; k < n_shift; k++) {
            cx_vect p = api->body_position(shift[k]);
            cx_vect moved = {p.x + shift_dx, p.y};
            api->body_set_position(shift[k], moved);
        }
        const double *t = targets + (i < target_rows ? i : target_rows - 1) * n_servos;
        for (int j = 0; j < n_servos; j++) {
            double angle = api->body_angle(children[j]) - api->body_angle(parents[j]);
            double speed = gain[j] * (t[j] - angle);
            double m = max_speed[j];
            speed = speed < m ? speed : m;     /* min(m, speed) */
            speed = speed > -m ? speed : -m;   /* max(-m, speed) */
            api->motor_set_rate(motors[j], -speed);
        }
        api->space_step(space, dt);
        if (ball && api->body_position(ball).y < ball_ground_y) {
            cx_vect v = api->body_velocity(ball);
            double w = api->body_angular_velocity(ball);
            if (!(v.x == 0.0 && w == 0.0)) {
                cx_vect damped = {v.x * ball_factor, v.y};
                api->body_set_velocity(ball, damped);
                api->body_set_angular_velocity(ball, w * ball_factor);
            }
        }
    }
    CX_CALL_END;
}

/* The telescoping arm of a wheeled body (robot_bridge.mobile.DriveByScene._extend), with
   the same operations in the same order: while |target - extension| > 1e-12, at most
   max_steps steps, each the arm's velocity set, a physics step, the extension moved and the
   ball's velocity and spin times decay. state: the extension (m) and the clock (s), read
   and written back. The steps taken. */
long cx_extend(const cx_api *api, void *space, void *arm, void *ball, double dt,
               double speed, double target, double sin_h, double cos_h, double decay,
               long max_steps, double *state)
{
    CX_CALL_BEGIN;
    double extension = state[0], time_s = state[1];
    long i = 0;
    for (; i < max_steps; i++) {
        double left = __builtin_fabs(target - extension);
        if (!(left > 1e-12))
            break;
        double full = speed * dt;
        double step = left < full ? left : full;           /* min(speed * dt, left) */
        double sign = target > extension ? 1.0 : -1.0;
        double v = sign * step / dt;
        cx_vect arm_v = {v * sin_h, -v * cos_h};
        api->body_set_velocity(arm, arm_v);
        api->space_step(space, dt);
        extension += sign * step;
        cx_vect b = api->body_velocity(ball);
        cx_vect damped = {b.x * decay, b.y * decay};
        api->body_set_velocity(ball, damped);
        api->body_set_angular_velocity(ball, api->body_angular_velocity(ball) * decay);
        time_s += dt;
    }
    state[0] = extension;
    state[1] = time_s;
    CX_CALL_END;
    return i;
}

/* The quantised camera's rasterised ball (robot_bridge.camera.PinholeCamera._lit_columns),
   row by row with the same operations in the same order as its numpy code, so that the
   counts are the same bit for bit: per row, the lit pixels of the whole image (count) and
   whether the column at the principal point is lit (on_axis, 0 or 1). */
void cx_lit_rows(long h, long w, double cy, double f, double fx, double sin_c, double cos_c,
                 double cos_half, double *count, double *on_axis)
{
    CX_CALL_BEGIN;
    const double cx = (double)w / 2.0;
    const long mid = w / 2;
    for (long r = 0; r < h; r++) {
        double y = (cy - ((double)r + 0.5)) / f;
        double a = y * sin_c + cos_c;
        double q = a / cos_half;
        double x2 = a > 0 ? (q * q - 1.0) - y * y : -1.0;
        double half_px = __builtin_sqrt(x2 > 0.0 ? x2 : 0.0) * fx;
        if (!(x2 >= 0)) half_px = -1.0;
        double first = __builtin_ceil((cx - 0.5) - half_px);
        first = first > 0 ? first : 0;                      /* clip(.., 0, w) */
        first = first < (double)w ? first : (double)w;
        double last = __builtin_floor((cx - 0.5) + half_px);
        last = last > -1 ? last : -1;                       /* clip(.., -1, w - 1) */
        last = last < (double)(w - 1) ? last : (double)(w - 1);
        double n = (last - first) + 1;
        n = n > 0 ? n : 0;                                  /* clip(.., 0, None) */
        count[r] = half_px >= 0 ? n : 0;
        on_axis[r] = (first <= mid && mid <= last && count[r] > 0) ? 1.0 : 0.0;
    }
    CX_CALL_END;
}

/* Arm the crash handler (cx_bodysize.engine.crashes). */
int cx_crash_report(const char *head, const char *tail, const char *record, const char *id)
{
    return cx_crash_install(head, tail, record, id);
}
"""

#: The library's source: the steps, and the crash handler (cx_bodysize.engine.crashes).
_SOURCE = crashes.HANDLER_C + _STEP_SOURCE

_API_FUNCTIONS = (
    "cpBodyGetAngle",
    "cpSimpleMotorSetRate",
    "cpSpaceStep",
    "cpBodyGetPosition",
    "cpBodyGetVelocity",
    "cpBodySetVelocity",
    "cpBodyGetAngularVelocity",
    "cpBodySetAngularVelocity",
    "cpBodySetPosition",
)


class _Api(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in _API_FUNCTIONS]


def fast_step_enabled() -> bool:
    """False when ``$CX_BODYSIZE_FAST_STEP`` is ``0``."""
    return os.environ.get("CX_BODYSIZE_FAST_STEP", "1").strip() != "0"


def _address(cdata) -> int:
    return int(ffi.cast("uintptr_t", cdata))


def _cache_folder() -> Path:
    from cx_bodysize.engine.compiled import cache_dir

    return cache_dir().parent / "stepper"


#: A stepper build's files, in its folder ``stepper/<key>/`` of the cache.
_LIBRARY = "stepper.so"
_MANIFEST = "manifest.json"
_KIND = "stepper_build"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _problem(build: Path) -> str | None:
    """Why the stepper build in folder ``build`` cannot be loaded (None: it can): its
    library must have the size and the sha256 its manifest recorded at build time."""
    try:
        manifest = json.loads((build / _MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return f"{_MANIFEST} is missing or unreadable"
    if not isinstance(manifest, dict) or manifest.get("kind") != _KIND:
        return f"{_MANIFEST} is not a stepper build's"
    if not isinstance(manifest.get("sha256"), str):
        return f"{_MANIFEST}, of an older version, records no sha256 of {_LIBRARY}"
    library = build / _LIBRARY
    try:
        size = library.stat().st_size
        digest = _sha256(library)
    except OSError:
        return f"{_LIBRARY} is missing or unreadable"
    if size != manifest.get("size"):
        return f"{_LIBRARY} has {size} bytes, {manifest.get('size')} at build time"
    if digest != manifest["sha256"]:
        return f"{_LIBRARY}: its sha256 is not the one recorded at build time"
    return None


def _compile(compiler: str, flags: list[str], build: Path) -> bool:
    """Compile the stepper into the folder ``build`` (made whole, or not at all); False,
    saying why, if it cannot be compiled."""
    work = Path(tempfile.mkdtemp(prefix=f"{build.name}.build-", dir=build.parent))
    try:
        src = work / "stepper.c"
        src.write_text(_SOURCE)
        out = work / _LIBRARY
        proc = subprocess.run(
            [compiler, *flags, str(src), "-o", str(out)], capture_output=True, text=True
        )
        if proc.returncode != 0 or not out.is_file():
            _log.warning(
                "cannot compile the robot's stepper (%s): it steps in Python",
                (proc.stdout + proc.stderr).strip()[-500:],
            )
            return False
        manifest = {
            "kind": _KIND,
            "size": out.stat().st_size,
            "sha256": _sha256(out),
            "built_at": time.time(),  # its identity in a crash record
        }
        (work / _MANIFEST).write_text(json.dumps(manifest))
        os.rename(work, build)  # atomic: a reader sees the whole build or none
        return True
    finally:
        shutil.rmtree(work, ignore_errors=True)  # (gone if renamed)


def _ident(build: Path) -> str:
    """The stepper build's identity in a crash record (its manifest's ``built_at``)."""
    try:
        built_at = json.loads((build / _MANIFEST).read_text(encoding="utf-8")).get("built_at")
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        built_at = None
    return crashes.build_id(built_at)


def _discard_or_say(build: Path) -> bool:
    """:func:`_discard`; False, saying why, if the build cannot be moved aside."""
    try:
        _discard(build)
    except OSError as exc:
        _log.warning("cannot move the stepper %s aside (%s): the robot steps in Python", build, exc)
        return False
    return True


def _discard(build: Path) -> None:
    """Move a damaged stepper build out of the way, then remove it."""
    aside = Path(tempfile.mkdtemp(prefix=f"{build.name}.damaged-", dir=build.parent))
    os.rename(build, aside)  # onto the empty folder
    shutil.rmtree(aside, ignore_errors=True)


@functools.cache
def _load(folder: str) -> tuple[ctypes.CDLL, _Api] | None:
    from cx_bodysize.engine.compiled import _locked, _notify

    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        _log.info("no C compiler: the robot steps in Python")
        return None
    flags = ["-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math", "-lm"]
    key = hashlib.sha256(
        (_SOURCE + " ".join(flags) + compiler + pymunk.version).encode()
    ).hexdigest()[:20]
    build = Path(folder) / key
    lock = Path(folder) / f"{key}.lock"
    # The library is checked before it is loaded (a damaged one crashed the process), once
    # per process: `_load` is cached, and a loaded library is not read again.
    problem = _problem(build) if build.exists() else "missing"
    if problem is not None:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with _locked(lock):
            problem = _problem(build) if build.exists() else None  # built by another process?
            if problem is not None:
                _notify(
                    f"the robot's stepper {build} is damaged ({problem}): "
                    "moving it aside and rebuilding it",
                    level=logging.WARNING,
                    logger=_log,
                )
                if not _discard_or_say(build):
                    return None
            if not build.exists() and not _compile(compiler, flags, build):
                return None
    # A build that crashed a process (cx_bodysize.engine.crashes) is rebuilt once; one
    # whose rebuild crashed too is not loaded.
    what = f"the robot's stepper build {key}"
    ident = _ident(build)
    action, line = crashes.verdict(what, build, ident)
    if action == "refuse":
        _notify(f"{line}; the robot steps in Python", level=logging.WARNING, logger=_log)
        return None
    if action == "rebuild":
        _notify(line, level=logging.WARNING, logger=_log)
        with _locked(lock):
            if _ident(build) == ident and not _discard_or_say(build):  # (else rebuilt since)
                return None
            if not build.exists() and not _compile(compiler, flags, build):
                return None
        ident = _ident(build)
    path = build / _LIBRARY
    try:
        dll = ctypes.CDLL(str(path))
    except OSError as exc:  # damaged: rebuilt next time
        _log.warning("cannot load %s (%s): removing it; the robot steps in Python", path, exc)
        shutil.rmtree(build, ignore_errors=True)
        return None
    crashes.arm(dll, "cx_crash_report", what, build, ident)
    p, d = ctypes.c_void_p, ctypes.c_double
    dll.cx_lit_rows.restype = None
    dll.cx_lit_rows.argtypes = [ctypes.c_long, ctypes.c_long, *[d] * 6, p, p]
    dll.cx_extend.restype = ctypes.c_long
    dll.cx_extend.argtypes = [ctypes.POINTER(_Api), p, p, p, *[d] * 6, ctypes.c_long, p]
    dll.cx_step.restype = None
    dll.cx_step.argtypes = [
        ctypes.POINTER(_Api), p, d, ctypes.c_long, ctypes.c_int,
        p, p, p, p, p, p, ctypes.c_long, p, d, d, p, ctypes.c_int, d,
    ]  # fmt: skip
    api = _Api(*(_address(ffi.addressof(lib, name)) for name in _API_FUNCTIONS))
    return dll, api


def library() -> tuple[ctypes.CDLL, _Api] | None:
    """The compiled stepper (built on first use), or None where it cannot be had."""
    return _load(str(_cache_folder()))


def _plain(space: pymunk.Space) -> bool:
    """Whether ``pymunk.Space.step`` on ``space`` would be only ``cpSpaceStep`` (no bodies
    to check, nothing added or removed later, no post-step callbacks, not threaded)."""
    s = space
    return not (
        s.threaded
        or s._bodies_to_check
        or s._add_later
        or s._remove_later
        or s._post_step_callbacks
    )


class Stepper:
    """Compiled steps of one scene: its space, its robot's servos, its rolling ball.

    Built by the scene for the servos it has now; :meth:`step` returns False (having done
    nothing) when it cannot step this scene exactly as the Python loop would.
    """

    def __init__(self, space: pymunk.Space, servos: list, ball: pymunk.Body | None, ball_ground_y: float, ball_factor: float) -> None:  # fmt: skip
        self.space, self.servos, self.ball = space, list(servos), ball
        self.ball_ground_y, self.ball_factor = float(ball_ground_y), float(ball_factor)
        n = len(self.servos)
        ptrs = ctypes.c_void_p * n
        self._children = ptrs(*(_address(s.child._body) for s in self.servos))
        self._parents = ptrs(*(_address(s.parent._body) for s in self.servos))
        self._motors = ptrs(*(_address(s.motor._constraint) for s in self.servos))
        # Read when the stepper is made; a servo whose gain or speed limit changed since
        # makes `step` decline (the Python loop reads them every step).
        self._gains = [s.gain for s in self.servos]
        self._max_speeds = [s.max_speed for s in self.servos]
        self._gain = np.array(self._gains, dtype=np.float64)
        self._max_speed = np.array(self._max_speeds, dtype=np.float64)
        self._space_ptr = _address(space._space)
        self._library: tuple | bool | None = None  # loaded at the first step
        self._ball_ptr = _address(ball._body) if ball is not None else None

    def _can(self) -> bool:
        return _plain(self.space) and not (
            [v.gain for v in self.servos] != self._gains
            or [v.max_speed for v in self.servos] != self._max_speeds
        )

    def step(
        self,
        dt: float,
        n: int,
        targets: np.ndarray | None = None,
        shift: list[pymunk.Body] | None = None,
        shift_dx: float = 0.0,
    ) -> bool:
        """``n`` steps of ``dt`` s. ``targets``, shape (rows, servos): the servo targets of
        step ``i`` in row ``i`` (the last row held after); default: the servos' own.
        ``shift``: bodies moved by ``shift_dx`` (m) along x before each step, as
        ``body.position = (body.position.x + shift_dx, body.position.y)`` moves them."""
        if not fast_step_enabled() or n < 1:
            return False
        if self._library is None:
            self._library = library() or False
        if not self._library or not self._can():
            return False
        dll, api = self._library
        shifted = None
        if shift:
            shifted = (ctypes.c_void_p * len(shift))(*(_address(b._body) for b in shift))
        if targets is None:
            targets = np.array([[s.target for s in self.servos]], dtype=np.float64)
        targets = np.ascontiguousarray(targets, dtype=np.float64)
        if targets.ndim != 2 or targets.shape[1] != len(self.servos) or not len(targets):
            raise ValueError(
                f"targets must have shape (rows, {len(self.servos)}), got {targets.shape}"
            )
        dll.cx_step(
            ctypes.byref(api),
            self._space_ptr,
            float(dt),
            int(n),
            len(self.servos),
            self._children,
            self._parents,
            self._motors,
            self._gain.ctypes.data,
            self._max_speed.ctypes.data,
            targets.ctypes.data,
            len(targets),
            self._ball_ptr,
            self.ball_ground_y,
            self.ball_factor,
            shifted,
            len(shift or ()),
            float(shift_dx),
        )
        for servo, value in zip(self.servos, targets[min(n, len(targets)) - 1], strict=True):
            servo.target = float(value)  # where the Python loop would have left them
        return True


class ArmStepper:
    """Compiled steps of a wheeled body's telescoping arm (``cx_extend``): the loop of
    `robot_bridge.mobile.DriveByScene._extend` in C, the kinematic ``arm`` and the rolling
    ``ball`` of ``space``.

    The heading does not change during the loop: its sine and cosine are Python's
    (``math.sin``, ``math.cos``), computed once by the caller. :meth:`extend` returns None
    (having done nothing) when it cannot step the scene exactly as the Python loop would.
    """

    def __init__(self, space: pymunk.Space, arm: pymunk.Body, ball: pymunk.Body) -> None:
        self.space, self.arm, self.ball = space, arm, ball
        self._space_ptr = _address(space._space)
        self._arm_ptr = _address(arm._body)
        self._ball_ptr = _address(ball._body)
        self._library: tuple | bool | None = None  # loaded at the first use
        self._state = (ctypes.c_double * 2)()

    def extend(
        self,
        dt: float,
        speed: float,
        target: float,
        sin_h: float,
        cos_h: float,
        decay: float,
        extension: float,
        time_s: float,
        max_steps: int,
    ) -> tuple[int, float, float] | None:
        """At most ``max_steps`` steps of ``dt`` s of the arm from ``extension`` (m) towards
        ``target`` (m) at ``speed`` (m/s), heading ``h`` given as ``sin_h``, ``cos_h``, the
        ball's velocity and spin times ``decay`` after each, ``time_s`` (s) advanced by
        ``dt`` a step: the steps taken, the extension and the clock; None if not here."""
        if not fast_step_enabled() or max_steps < 1:
            return None
        if self._library is None:
            self._library = library() or False
        if not self._library or not _plain(self.space):
            return None
        dll, api = self._library
        state = self._state
        state[0], state[1] = float(extension), float(time_s)
        n = dll.cx_extend(
            ctypes.byref(api),
            self._space_ptr,
            self._arm_ptr,
            self._ball_ptr,
            float(dt),
            float(speed),
            float(target),
            float(sin_h),
            float(cos_h),
            float(decay),
            int(max_steps),
            state,
        )
        return int(n), state[0], state[1]
