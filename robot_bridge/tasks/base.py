"""What every task environment shares: the Gymnasium base, seeds, options, rendering, and
the one loop that runs an agent in an environment.

A task is a Gymnasium env over its scene: ``reset`` builds the scene for a seed,
``step`` runs the motor program of an action and observes the next trial. Its action
space is ``Discrete(1 + 2 M)`` for M options (see :mod:`robot_bridge.agent`), its
observation ``(alpha, beta, E_m, size_px, usable)``. An experiment is a protocol around an
agent and an env: :func:`run_episode`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = [
    "HasBody",
    "HasPlasticity",
    "TaskEnv",
    "check_seed",
    "network_angles",
    "observation_vector",
    "run_episode",
]


class HasBody:
    """The mixin of a task config with a ``body`` field (a name or a description file,
    `robot_bridge.bodies.load_body`): on construction, before any work, the body must load
    and have every motor program of the class's ``needs`` (named ``task``); else one
    `~cx_bodysize.validation.ParamError` line ("gap crossing needs a step program; body
    NAME has none")."""

    #: The task's name in messages, and the motor programs it needs of a body.
    task: str = "the task"
    needs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        from cx_bodysize.validation import ParamError
        from robot_bridge.bodies import BodyError, check_programs, load_body

        try:
            check_programs(load_body(self.body), self.task, self.needs)
        except BodyError as exc:
            raise ParamError(f"{type(self).__name__}.body = {self.body!r}: {exc}") from None

    @property
    def robot_body(self):
        """The :class:`~robot_bridge.bodies.Body` this config names, its camera quantised
        as the config's ``quantise`` says (a config without the field keeps the body's)."""
        import dataclasses

        from robot_bridge.bodies import load_body

        body = load_body(self.body)
        quantise = getattr(self, "quantise", None)
        if quantise is None or bool(quantise) == body.camera.quantise:
            return body
        return dataclasses.replace(
            body, camera=dataclasses.replace(body.camera, quantise=bool(quantise))
        )


class HasPlasticity:
    """The mixin of a task config whose Eq. 3 parameters are its ``plasticity`` table (a
    :class:`~cx_bodysize.plasticity.PlasticityParams`, ``[config.plasticity]`` in a file),
    as its loop's sizes are ``loop``.

    Before cx_bodysize 0.2.0 these were flat fields (``delta_v_th``, ``explore_prob`` and,
    for the gap and the opening, ``v_th_init``). The old keys are read until the next
    release, with a ``FutureWarning``: in files, ``--set`` and sweeps (``renamed``), as
    flags (``--delta-v-th``, which stay), as constructor keywords
    (:func:`~cx_bodysize.validation.renamed`) and as attributes."""

    #: The old flat keys and where they went.
    renamed = {
        "delta_v_th": "plasticity.delta_v_th",
        "explore_prob": "plasticity.explore_prob",
        "v_th_init": "plasticity.v_th_init",
    }
    #: Values the flat layout could not set: left out of :meth:`digest_form` when they have
    #: them (the catch's V_th started at 0, PlasticityParams' default).
    implicit: dict = {}

    def digest_form(self) -> dict:
        """The config as plain data in the flat layout of cx_bodysize 0.2, for the digest
        in a sweep's task keys: a config keeps its key (and a sweep its finished tasks)
        across the move of these fields into ``plasticity``."""
        from cx_bodysize.validation import to_dict

        data = to_dict(self)
        table = data.pop("plasticity")
        for old, new in self.renamed.items():
            leaf = new.split(".", 1)[1]
            if leaf in table:
                data[old] = table.pop(leaf)
        for key, value in self.implicit.items():
            leaf = key.split(".", 1)[1]
            if table.get(leaf) == value:
                table.pop(leaf)
        if table:
            data["plasticity"] = table
        return data

    def _old(self, name: str) -> float:
        import warnings

        warnings.warn(
            f"{type(self).__name__}.{name} is deprecated: read "
            f"{type(self).__name__}.plasticity.{name} (since cx_bodysize 0.2.0); the old "
            "name is read until the next release",
            FutureWarning,
            stacklevel=3,
        )
        return getattr(self.plasticity, name)

    @property
    def delta_v_th(self) -> float:
        """Deprecated: ``plasticity.delta_v_th``."""
        return self._old("delta_v_th")

    @property
    def explore_prob(self) -> float:
        """Deprecated: ``plasticity.explore_prob``."""
        return self._old("explore_prob")

    @property
    def v_th_init(self) -> float:
        """Deprecated: ``plasticity.v_th_init``."""
        return self._old("v_th_init")


def _gym():
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        raise ImportError("gymnasium is needed for the task environments") from None
    return gymnasium


def network_angles(alpha: float, beta: float) -> tuple[float, float] | None:
    """The PB network's inputs from the camera's signed angles, or None if unusable.

    ``CatchScene.acquire_parallax`` measures the ball's direction from the displacement
    direction with a sign (which side of the displacement line the ball is on). For a ball
    close to the feet (nearer than about 16 cm, measured in docs/robot.md) it lies on the
    far side of that line and both angles are negative; the triangle of Eq. 1 is the same,
    mirrored, so the network takes the unsigned angles. Angles of opposite sign, non-finite, or with abs(beta) <=
    abs(alpha) give no parallax. All angles are in rad.
    """
    if not (math.isfinite(alpha) and math.isfinite(beta)) or alpha * beta <= 0:
        return None
    a, b = abs(alpha), abs(beta)
    if not 0 < a < b < math.pi:
        return None
    return a, b


def check_seed(seed) -> None:
    """A reset's seed: None or an integer >= 0."""
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ValueError(f"seed must be an integer >= 0, got seed={seed!r}")


#: The largest image size (px) an observation reports by default: Darwin-OP2's 240 rows
#: (a task env reports up to its body's camera's ``height_px``).
MAX_SIZE_PX = 240.0


def observation_vector(
    angles, E_m: float, size_px: float, max_size_px: float = MAX_SIZE_PX
) -> np.ndarray:
    """A task's observation: the unsigned angles (0 without parallax, rad), the baseline
    (m, clipped to [0, 1]), the target's image size (px, clipped to [0, ``max_size_px``],
    the camera's rows; 0 unseen) and whether the parallax is usable (1) or not (0)."""
    a, b = angles if angles is not None else (0.0, 0.0)
    size = 0.0 if not math.isfinite(size_px) else min(max(size_px, 0.0), max_size_px)
    return np.array([a, b, min(max(E_m, 0.0), 1.0), size, float(angles is not None)])


class TaskEnv(_gym().Env):
    """The base of the task environments: the spaces, the seed, the options and the side
    view. A subclass calls ``_init_spaces(M, render_mode)`` for its M motor options, sets
    :attr:`option_keys` (the ``reset`` options it takes), and implements ``reset`` (with
    ``_seed`` first, which checks the seed and the options before any work) and ``step``
    (with ``_check_action`` first)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}
    #: The keys ``reset(options=...)`` accepts.
    option_keys: tuple[str, ...] = ()

    def _init_spaces(
        self, n_options: int, render_mode: str | None, max_size_px: float = MAX_SIZE_PX
    ) -> None:
        gym = _gym()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.max_size_px = float(max_size_px)
        high = np.array([math.pi, math.pi, 1.0, self.max_size_px, 1.0])
        self.observation_space = gym.spaces.Box(low=np.zeros(5), high=high, dtype=np.float64)
        self.action_space = gym.spaces.Discrete(1 + 2 * n_options)
        self._done = True
        self.scene = None

    def _seed(self, seed, options) -> int:
        """Check the seed and the options before any work; the episode's seed."""
        check_seed(seed)
        if options is not None:
            if not isinstance(options, dict):
                raise TypeError(f"options must be a dict or None, got {options!r}")
            unknown = sorted(set(options) - set(self.option_keys))
            if unknown:
                known = ", ".join(self.option_keys) or "none"
                raise ValueError(
                    f"{type(self).__name__}.reset got unknown options {unknown} (known: {known})"
                )
        super().reset(seed=None if seed is None else int(seed))
        # Gymnasium's convention: reset(seed=s) makes the episode reproducible; reset() with
        # no seed continues the environment's generator, so successive episodes differ.
        return int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))

    def _check_action(self, action) -> None:
        if self._done:
            raise RuntimeError("the episode has ended: call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(
                f"action must be an integer in [0, {self.action_space.n - 1}] (0: none, 1 + 2i: "
                f"option i fired, 2 + 2i: option i explored), got {action!r}"
            )

    def render(self):
        """The side view as an RGB array (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or self.scene is None:
            return None
        return side_view(self.scene)


def side_view(scene) -> np.ndarray:
    """The scene in side view (`robot_bridge.viz.draw`) as an RGB array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from robot_bridge import viz

    fig = Figure(figsize=(4.5, 2.8), dpi=72)
    FigureCanvasAgg(fig)
    viz.draw(scene, fig.add_subplot(), rays=True)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def run_episode(
    env,
    agent,
    *,
    seed: int | None = None,
    options: dict | None = None,
    on_trial: Callable[[dict, dict], None] | None = None,
) -> int:
    """Run ``agent`` in ``env`` for one episode; the number of trials.

    Each trial is ``agent.act(observation)``, ``env.step(action)``, then
    ``agent.learn(info["success"])``; ``on_trial(before, after)`` is called with the info
    of the observation the trial decided on and the info the step returned.
    """
    observation, info = env.reset(seed=seed, options=options)
    trials = 0
    while True:
        action = agent.act(observation)
        observation, _, terminated, truncated, after = env.step(action)
        agent.learn(after["success"])
        trials += 1
        if on_trial is not None:
            on_trial(info, after)
        if terminated or truncated:
            return trials
        info = after
