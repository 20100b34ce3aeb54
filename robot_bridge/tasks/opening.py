"""The opening task: a lintel the robot walks under upright, crouched, or turns back from.

:class:`OpeningEnv` (``cx_bodysize/Opening-v0``) is the robot before a lintel (the scene of
its body's kind, :func:`scene_class`: :class:`~robot_bridge.opening.OpeningScene` for a
humanoid, :class:`~robot_bridge.mobile_opening.MobileOpeningScene` for Hello Robot
Stretch), one step per lintel: the observation the
mark's parallax ``(alpha, beta, E_m, mark_px, usable)`` taken after the approach; the
action ``0`` turn back, ``1``/``2`` pass upright (fired / explored), ``3``/``4`` pass
crouched (a body without a ``pass`` program has only the upright pass and the
actions 0-2: `OpeningConfig.passes`); the reward +1 for a pass without contact, -1 for a contact. Heights and start
distances are drawn from the seed; ``switch_helmet_at`` gives or takes the helmet after
that many lintels (``info["switch"]``); ``phases=("learn", "test")`` adds the test grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from cx_bodysize.plasticity import PlasticityParams
from cx_bodysize.validation import Validated, param, renamed
from robot_bridge.agent import option_of
from robot_bridge.opening import PASSES, WORLD_TOP_M
from robot_bridge.tasks.base import (
    HasBody,
    HasPlasticity,
    TaskEnv,
    network_angles,
    observation_vector,
)

__all__ = [
    "GRID_ABOVE_M",
    "GRID_BELOW_M",
    "LINTELS",
    "OPENING_ENV_ID",
    "TEST_MARGIN_M",
    "OpeningConfig",
    "OpeningEnv",
    "physics",
    "scene_class",
]

#: The id of :class:`OpeningEnv` in Gymnasium's registry.
OPENING_ENV_ID = "cx_bodysize/Opening-v0"
#: Lintels of the learning phase by default (the registered env's ``max_episode_steps``).
LINTELS = 160
#: The frozen test reaches this far beyond the learning lintels at each end (m).
TEST_MARGIN_M = 0.01
#: The read-out grid reaches this far below and above the learning lintels (m).
GRID_BELOW_M, GRID_ABOVE_M = 0.04, 0.03


@renamed
@dataclass(frozen=True)
class OpeningConfig(HasPlasticity, HasBody, Validated):
    """The robot before lintels (units in the names: m, deg, mV, px).

    ``lintels`` learning lintels of heights uniform in [``lintel_min_m``, ``lintel_max_m``]
    (above the floor, below the world's top), the lintel ``start_m`` to ``start_m + 0.05``
    ahead of the toes; helmet ``head_extension_m``, ``switch_head_extension_m`` after
    ``switch_helmet_at`` lintels (0: never); the approach stops with the mark
    ``elevation_deg`` up in the squatting image. ``plasticity``: Eq. 3 for both neurons
    (``[config.plasticity]``; its flat keys of before read for a release,
    :class:`~robot_bridge.tasks.base.HasPlasticity`); ``centroid_noise_px`` (px), ``quantise`` and
    ``frames_per_look`` as in the gap. The frozen
    test: ``test_repeats`` approaches to each height from ``test_lo_m`` to ``test_hi_m`` in
    steps of ``test_step_m``. A height of 0 is the body's (`lintel_range_m`, `test_range_m`):
    the lintels from `~robot_bridge.opening.body_lintel_range_m` with both helmets, the test
    `TEST_MARGIN_M` beyond them at each end. ``adopt_tolerance``: a learned clearance within
    this fraction of the true one. ``init_model``: a ``model.json`` to go on training.
    ``body``: the robot (`robot_bridge.bodies.load_body`: a name or a description file).
    ``passes``: the passes, one neuron each: ``"upright,crouched"``, ``"upright"``, or
    ``""`` the body's (both with a ``pass`` program, else upright only); the crouched one on
    a body without a ``pass`` program is refused in one line.
    """

    lintels: int = param(LINTELS, ge=1, le=100_000)
    lintel_min_m: float = param(0.0, ge=0, lt=WORLD_TOP_M)  # m, 0: the body's
    lintel_max_m: float = param(0.0, ge=0, lt=WORLD_TOP_M)  # m, 0: the body's
    start_m: float = param(0.9, ge=0.1, le=1.9)  # m
    head_extension_m: float = param(0.0, ge=0, le=0.3)  # m
    switch_helmet_at: int = param(100, ge=0, le=100_000)
    switch_head_extension_m: float = param(0.06, ge=0, le=0.3)  # m
    elevation_deg: float = param(20.0, gt=5, lt=40)  # deg
    plasticity: PlasticityParams = field(
        default_factory=partial(PlasticityParams, delta_v_th=0.1, v_th_init=0.9, explore_prob=0.3)
    )
    centroid_noise_px: float = param(0.5, ge=0)  # px
    quantise: bool = True
    frames_per_look: int = param(4, ge=1, le=100)
    test_lo_m: float = param(0.0, ge=0, lt=WORLD_TOP_M)  # m, 0: the body's
    test_hi_m: float = param(0.0, ge=0, lt=WORLD_TOP_M)  # m, 0: the body's
    test_step_m: float = param(0.02, gt=0)  # m
    test_repeats: int = param(1, ge=1, le=1000)
    adopt_tolerance: float = param(0.10, gt=0)
    init_model: str = ""
    body: str = "darwin_op2"
    passes: str = param("", choices=("", "upright", "upright,crouched"))

    task = "the opening"
    needs = ("stand", "parallax", "walk|drive")

    def _check(self) -> None:
        if self.switch_helmet_at >= self.lintels:
            raise self.fail(f"needs switch_helmet_at < lintels, got {self.switch_helmet_at!r}")

    def __post_init__(self) -> None:
        super().__post_init__()  # the fields, then the body (HasBody)
        body = self.robot_body
        if body.kind == "mobile_manipulator" and not body.params.has_side_view:
            raise self.fail(
                f"body = {self.body!r}: the opening of a wheeled body needs its side view "
                f"([side_view] in its description); body {body.name} has none"
            )
        if "crouched" in self.passes and not body.has("pass"):
            raise self.fail(
                f"passes = {self.passes!r}: the crouched neuron needs a pass program (a "
                f"crouched pass); body {body.name} has none: it cannot lower itself"
            )
        ranges = (
            ("lintel_min_m", "lintel_max_m", self.lintel_range_m),
            ("test_lo_m", "test_hi_m", self.test_range_m),
        )
        for lo, hi, (a, b) in ranges:
            if not 0 < a < b < WORLD_TOP_M:
                given = [n for n in (lo, hi) if not getattr(self, n)]
                mine = f" ({' and '.join(given)} from the body {self.body})" if given else ""
                raise self.fail(f"needs {lo} < {hi}, got {a!r}, {b!r}{mine}")
        lo, hi = self.test_range_m
        n = math.floor((hi - lo) / self.test_step_m + 1e-9) + 1
        if n * self.test_repeats > 100_000:
            raise self.fail(
                "has a test of more than 100,000 approaches (test_step_m, test_repeats)"
            )

    @property
    def options(self) -> tuple[str, ...]:
        """The passes (`robot_bridge.opening.PASSES`' keys), one output neuron each."""
        if self.passes:
            return tuple(self.passes.split(","))
        return tuple(PASSES) if self.robot_body.has("pass") else ("upright",)

    @property
    def helmets_m(self) -> tuple[float, float]:
        """The run's two helmets (m), before and after the switch (or the unused one)."""
        return (self.head_extension_m, self.switch_head_extension_m)

    @property
    def lintel_range_m(self) -> tuple[float, float]:
        """The learning lintels' lowest and highest heights (m): the fields, a 0 the
        body's (`~robot_bridge.opening.body_lintel_range_m` with both of `helmets_m`,
        whether or not the switch comes, so a run without it meets the same lintels)."""
        lo, hi = self.lintel_min_m, self.lintel_max_m
        if not (lo and hi):
            a, b = physics(self.robot_body).body_lintel_range_m(self.robot_body, self.helmets_m)
            lo, hi = lo or a, hi or b
        return lo, hi

    @property
    def test_range_m(self) -> tuple[float, float]:
        """The frozen test's lowest and highest heights (m): the fields, a 0
        `TEST_MARGIN_M` beyond `lintel_range_m`."""
        lo, hi = self.test_lo_m, self.test_hi_m
        if not (lo and hi):
            a, b = self.lintel_range_m
            lo, hi = lo or round(a - TEST_MARGIN_M, 6), hi or round(b + TEST_MARGIN_M, 6)
        return lo, hi

    @property
    def grid_m(self) -> np.ndarray:
        """Where the learned clearances are read (m): 1 cm steps from `GRID_BELOW_M` under
        `lintel_range_m` to `GRID_ABOVE_M` over it (Darwin-OP2: 33 to 58 cm)."""
        lo, hi = self.lintel_range_m
        return np.round(np.arange(lo - GRID_BELOW_M, hi + GRID_ABOVE_M + 1e-4, 0.01), 4)

    @property
    def test_heights(self) -> np.ndarray:
        """The frozen test's lintel heights, m."""
        lo, hi = self.test_range_m
        n = int(math.floor((hi - lo) / self.test_step_m + 1e-9))
        return np.round(lo + np.arange(n + 1) * self.test_step_m, 6)


def physics(body):
    """The module of the opening's physics for a body's kind: `robot_bridge.opening` for a
    humanoid, `robot_bridge.mobile_opening` for a mobile manipulator; each has
    ``true_clearance_m(scene, option)`` and ``body_lintel_range_m(body, helmets)``."""
    if body.kind == "mobile_manipulator":
        from robot_bridge import mobile_opening as module
    else:
        from robot_bridge import opening as module
    return module


def scene_class(body):
    """The opening's scene of a body's kind: `~robot_bridge.opening.OpeningScene` or
    `~robot_bridge.mobile_opening.MobileOpeningScene`."""
    module = physics(body)
    return getattr(module, "MobileOpeningScene", None) or module.OpeningScene


def opening_streams(seed: int):
    """The lintels', the scene's, the model's and the test's seed sequences of a seed."""
    return np.random.SeedSequence([int(seed), 0x0DE]).spawn(4)


class OpeningEnv(TaskEnv):
    """The robot before a lintel as a Gymnasium environment (see the module's docstring)."""

    def __init__(self, config=None, render_mode: str | None = None, *, phases=("learn",)):
        self.config = OpeningConfig() if config is None else config
        if not isinstance(self.config, OpeningConfig):
            raise TypeError(f"config must be an OpeningConfig, got {config!r}")
        if not phases or any(p not in ("learn", "test") for p in phases):
            raise ValueError(f"phases must be names of ('learn', 'test'), got {phases!r}")
        self.phases = tuple(phases)
        self._init_spaces(
            len(self.config.options), render_mode, self.config.robot_body.camera.height_px
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The first lintel, the robot after its approach; returns (observation, info)."""
        s = self._seed(seed, options)
        c = self.config
        lintel_ss, scene_ss, self.model_seed_sequence, test_ss = opening_streams(s)
        rng, test_rng = np.random.default_rng(lintel_ss), np.random.default_rng(test_ss)
        heights = rng.uniform(*c.lintel_range_m, c.lintels)
        test_h = np.repeat(c.test_heights, c.test_repeats)
        by_phase = {
            "learn": (heights, c.start_m + rng.uniform(0, 0.05, c.lintels)),
            "test": (test_h, c.start_m + test_rng.uniform(0, 0.05, test_h.size)),
        }
        self._lintels = [
            (p, i, h, d)
            for p in self.phases
            for i, (h, d) in enumerate(zip(*by_phase[p], strict=True))
        ]
        self.scene = scene_class(c.robot_body)(
            float(heights[0]),
            scene_ss,
            head_extension_m=c.head_extension_m,
            elevation_deg=c.elevation_deg,
            centroid_noise_px=c.centroid_noise_px,
            frames_per_look=c.frames_per_look,
            body=c.robot_body,
        )
        self.seed_value, self._at, self.switch, self._done = s, 0, None, False
        return self._observe(), dict(self._info)

    def _observe(self) -> np.ndarray:
        phase, i, h, start = self._lintels[self._at]
        scene = self.scene
        scene.set_lintel(float(h), float(start))
        self._info = {"phase": phase, "trial": i, "lintel_m": scene.lintel_height_m}
        self._info.update(helmet_m=scene.head_extension_m, t_start_s=scene.time_s)
        scene.approach()
        alpha, beta, E = scene.acquire_parallax()
        angles = network_angles(alpha, beta)
        self._info.update(alpha_signed=alpha, beta_signed=beta, E_m=E, t_decide_s=scene.time_s)
        return observation_vector(angles, E, scene.last_size_px, scene.camera_params.height_px)

    def step(self, action):
        """Turn back (0), pass upright (1, 2) or crouched (3, 4); returns (observation,
        reward, terminated, truncated, info), ``info["success"]`` a pass without contact
        (None without a pass)."""
        self._check_action(action)
        option, _ = option_of(int(action))
        scene = self.scene
        success = None if option is None else scene.pass_through(self.config.options[option])
        done = {"success": success, "t_stop_s": scene.time_s}
        reward = 0.0 if success is None else (1.0 if success else -1.0)
        self._at += 1
        c = self.config
        if c.switch_helmet_at and self._at == c.switch_helmet_at:
            self.switch = done["switch"] = {"at": self._at, "helmet_m": c.switch_head_extension_m}
            scene.set_helmet(c.switch_head_extension_m)
        self._done = self._at >= len(self._lintels)
        if self._done:
            return np.array(self.observation_space.low), reward, True, False, done
        return self._observe(), reward, False, False, {**self._info, **done}
