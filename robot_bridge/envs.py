"""Gymnasium environments over the catch scene: the robot's senses in, motor programs out.

:class:`CatchEnv` (registered as ``cx_bodysize/Catch-v0``) runs the catch protocol of
:mod:`robot_bridge.experiments.catch` (the same balls, the same scene and noise for a seed)
with the decision left to an agent:

observation
    What the robot's camera and proprioception give at each decision: the elevation
    angles alpha (standing) and beta (crouched) from the camera's displacement direction,
    unsigned (rad), the baseline E (m), the ball's image size standing (px), and whether the
    parallax is usable (1) or not (0: the ball out of view, or beta <= alpha).
action
    ``0`` approach (walk on: a give-up), ``1`` reach (and stay where it stands after a
    miss, to decide again), ``2`` explore (reach, and walk on after a miss, as after a
    give-up). The catch loop's decision neuron chooses 1 when it fires and 2 when a silent
    decision is explored.
reward
    +1 for a catch, -1 for a miss, 0 for an approach.

An episode is the whole protocol: it terminates when every ball is caught and is truncated
after ``max_trials`` decisions. ``reset(seed=...)`` seeds the balls, the scene and the
camera. :class:`CXAgent` is the body-size model as an agent: on the same seed it makes
the same decisions as :func:`~robot_bridge.experiments.catch.run_catch`
(``tests/test_ecosystem.py``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cx_bodysize.model import BodySizeModel
from robot_bridge.experiments.catch import CatchConfig, _streams, ball_sequence
from robot_bridge.experiments.common import new_model
from robot_bridge.loop import Action, CatchLoop
from robot_bridge.scene import CatchScene

__all__ = ["ENV_ID", "CatchEnv", "CXAgent", "register_envs"]

#: The id of :class:`CatchEnv` in Gymnasium's registry.
ENV_ID = "cx_bodysize/Catch-v0"


def _gym():
    try:
        import gymnasium
    except ImportError:
        raise ImportError(
            "gymnasium is needed for the environments; install the extra: "
            "pip install 'cx_bodysize[gym]'"
        ) from None
    return gymnasium


def _base():
    return _gym().Env


class CatchEnv(_base()):
    """The catch protocol as a Gymnasium environment (see the module's docstring).

    Parameters
    ----------
    config : CatchConfig, optional
        The protocol: the tool, the balls, the noise, ``max_trials``, ``loop``
        (default: ``CatchConfig()``, the 12 cm tool).
    render_mode : {None, "rgb_array"}
        ``"rgb_array"`` renders the side view (`robot_bridge.viz.draw`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: CatchConfig | None = None, render_mode: str | None = None) -> None:
        gym = _gym()
        self.config = CatchConfig() if config is None else config
        if not isinstance(self.config, CatchConfig):
            raise TypeError(f"config must be a CatchConfig, got {config!r}")
        if self.config.switch_tool_at_ball:
            raise ValueError("CatchEnv runs one body: give a config without switch_tool_at_ball")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        high = np.array([math.pi, math.pi, 1.0, 240.0, 1.0])
        self.observation_space = gym.spaces.Box(low=np.zeros(5), high=high, dtype=np.float64)
        self.action_space = gym.spaces.Discrete(3)
        self._loop: CatchLoop | None = None
        self._done = True
        self._obs = None

    # -- the protocol -------------------------------------------------------------------
    def _observe(self) -> np.ndarray:
        self._obs = self._loop.observe()
        o = self._obs
        a, b = o.angles if o.angles is not None else (0.0, 0.0)
        return np.array(
            [
                a,
                b,
                min(max(o.E_m, 0.0), 1.0),
                min(max(o.ball_px, 0.0), 240.0),
                float(o.angles is not None),
            ]
        )

    def _info(self) -> dict:
        o = self._obs
        return {
            "ball": self._loop.ball,
            "trial": self._loop.trial,
            "near": o.near,
            "usable": o.angles is not None,
            "alpha_signed": o.alpha,
            "beta_signed": o.beta,
            "distance_m": o.distance_m,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start the protocol: the first ball, the robot standing; returns (observation, info)."""
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
        ):
            raise ValueError(f"seed must be an integer >= 0, got seed={seed!r}")
        super().reset(seed=None if seed is None else int(seed))
        # Gymnasium's convention: reset(seed=s) makes the episode reproducible; reset() with
        # no seed continues the environment's generator, so successive episodes differ.
        s = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        self.seed_value = s
        c = self.config
        scene_ss, self.model_seed_sequence = _streams(s)
        self._distances = ball_sequence(s, c.balls, c.d_min_m, c.d_max_m)
        scene = CatchScene(
            c.tool_length_m,
            float(self._distances[0]),
            seed=scene_ss,
            centroid_noise_px=c.centroid_noise_px,
            step_noise=c.step_noise,
            frames_per_look=c.frames_per_look,
        )
        self._loop = CatchLoop(scene, None, c.loop)
        self._done = False
        return self._observe(), self._info()

    def step(self, action):
        """Run the motor program of ``action``; returns (observation, reward, terminated,
        truncated, info), ``info["success"]`` the camera's judgement of a reach."""
        if self._done:
            raise RuntimeError("the episode has ended: call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(
                f"action must be 0 (approach), 1 (reach) or 2 (explore), got {action!r}"
            )
        loop = self._loop
        act = Action(int(action))
        if self._obs.angles is None and act is not Action.APPROACH:
            act = (
                Action.APPROACH
            )  # nothing to reach for: the ball is out of view or gives no parallax
        ball_before = loop.ball
        success = loop.act(act, self._obs)
        loop.trial += 1
        reward = 0.0 if success is None else (1.0 if success else -1.0)
        terminated = loop.ball >= self.config.balls
        if loop.ball > ball_before and not terminated:
            loop.scene.stand()
            loop.scene.place_ball(float(self._distances[loop.ball]))
        truncated = not terminated and loop.trial >= self.config.max_trials
        self._done = terminated or truncated
        info = {"success": success, "action_taken": int(act)}
        if self._done:
            return (
                np.array(self.observation_space.low),
                reward,
                terminated,
                truncated,
                {**info, "ball": loop.ball},
            )
        obs = self._observe()
        return obs, reward, terminated, truncated, {**self._info(), **info}

    def render(self):
        """The side view as an RGB array (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or self._loop is None:
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from robot_bridge import viz

        fig = Figure(figsize=(4.5, 2.8), dpi=72)
        FigureCanvasAgg(fig)
        viz.draw(self._loop.scene, fig.add_subplot(), rays=True)
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


class CXAgent:
    """The body-size model as an agent of :class:`CatchEnv`: the PB and its decision
    neuron decide, Eq. 3 learns from the reward.

    Parameters
    ----------
    model : BodySizeModel, optional
        The model (default: a fresh one for the env's config, seeded as ``run_catch`` seeds
        it; made at the first :meth:`act` after a reset).
    learn : bool
        Apply Eq. 3 (False: a frozen model that never explores).
    """

    def __init__(self, model: BodySizeModel | None = None, *, learn: bool = True) -> None:
        self.model = model
        self.learn = learn
        self._decision = None

    def act(self, observation, info: dict, env: CatchEnv) -> int:
        """The action for an observation: reach if the neuron fires, explore (sometimes,
        near) if it is silent, else approach."""
        if self.model is None:
            self.model = new_model(env.config, env.model_seed_sequence)
        if not observation[4]:
            self._decision = None
            return int(Action.APPROACH)
        explore = None if self.learn and info["near"] else False
        self._decision = self.model.decide(
            float(observation[0]), float(observation[1]), explore=explore
        )
        d = self._decision
        return int(Action.REACH if d.fired else Action.EXPLORE if d.explore else Action.APPROACH)

    def observe(self, reward: float, info: dict) -> Any:
        """Learn from the outcome of the last action (Eq. 3); returns the Outcome or None."""
        if self._decision is None or not self.learn:
            return None
        return self.model.learn(self._decision, info["success"])


def register_envs() -> None:
    """Register :class:`CatchEnv` as ``cx_bodysize/Catch-v0`` (idempotent)."""
    gym = _gym()
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="robot_bridge.envs:CatchEnv")


register_envs()
