"""Gymnasium environments over the robot's scenes: the robot's senses in, motor programs out.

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

:class:`GapEnv` (``cx_bodysize/GapCross-v0``) is the robot at a gap
(:mod:`robot_bridge.experiments.gap_robot`, its learning phase): one step per gap, the
observation the far edge's parallax (alpha, beta, E, the mark's image size crouched,
usable), the action ``0`` give up or ``1`` stride, the reward +1 when the foot lands on the
far floor and -1 when it drops into the gap. :class:`GapCXAgent` is its passable neuron as
an agent, with the same decisions as ``run_gap_robot`` on the same seed.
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

__all__ = ["ENV_ID", "GAP_ENV_ID", "CatchEnv", "CXAgent", "GapCXAgent", "GapEnv", "register_envs"]

#: The id of :class:`CatchEnv` in Gymnasium's registry.
ENV_ID = "cx_bodysize/Catch-v0"
#: The id of :class:`GapEnv` in Gymnasium's registry.
GAP_ENV_ID = "cx_bodysize/GapCross-v0"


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
        _check_seed(seed)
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
        return _side_view(self._loop.scene)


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


def _side_view(scene) -> np.ndarray:
    """The scene in side view (`robot_bridge.viz.draw`) as an RGB array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from robot_bridge import viz

    fig = Figure(figsize=(4.5, 2.8), dpi=72)
    FigureCanvasAgg(fig)
    viz.draw(scene, fig.add_subplot(), rays=True)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def _check_seed(seed) -> None:
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ValueError(f"seed must be an integer >= 0, got seed={seed!r}")


class GapEnv(_base()):
    """The robot at a gap as a Gymnasium environment (see the module's docstring).

    Parameters
    ----------
    config : GapRobotConfig, optional
        The gaps (``gaps`` of them, widths and edge margins as ``run_gap_robot`` draws them
        for the seed), the camera noise and the stride (default ``GapRobotConfig()``).
    render_mode : {None, "rgb_array"}
        ``"rgb_array"`` renders the side view (`robot_bridge.viz.draw`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config=None, render_mode: str | None = None) -> None:
        from robot_bridge.experiments.gap_robot import GapRobotConfig

        gym = _gym()
        self.config = GapRobotConfig() if config is None else config
        if not isinstance(self.config, GapRobotConfig):
            raise TypeError(f"config must be a GapRobotConfig, got {config!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        high = np.array([math.pi, math.pi, 1.0, 240.0, 1.0])
        self.observation_space = gym.spaces.Box(low=np.zeros(5), high=high, dtype=np.float64)
        self.action_space = gym.spaces.Discrete(2)
        self._scene = None
        self._done = True

    def _observe(self) -> np.ndarray:
        from robot_bridge.loop import network_angles

        alpha, beta, E = self._scene.acquire_parallax()
        self._angles = network_angles(alpha, beta)
        a, b = self._angles if self._angles is not None else (0.0, 0.0)
        size = self._scene.ball_size_px
        return np.array(
            [
                a,
                b,
                min(max(E, 0.0), 1.0),
                0.0 if not math.isfinite(size) else min(max(size, 0.0), 240.0),
                float(self._angles is not None),
            ]
        )

    def _next_gap(self) -> np.ndarray:
        i = self._gap
        self._scene.set_gap(float(self._widths[i]), float(self._margins[i]))
        return self._observe()

    def _info(self) -> dict:
        return {
            "gap": self._gap,
            "gap_m": self._scene.gap_m,  # ground truth, for the record only
            "usable": self._angles is not None,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The first gap, the robot standing at its edge; returns (observation, info)."""
        from robot_bridge.experiments.gap_robot import _streams
        from robot_bridge.stride import GapScene, StrideParams

        _check_seed(seed)
        super().reset(seed=None if seed is None else int(seed))
        s = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        self.seed_value = s
        c = self.config
        gaps_ss, scene_ss, self.model_seed_sequence, _ = _streams(s)
        rng = np.random.default_rng(gaps_ss)
        self._widths = rng.uniform(c.gap_min_m, c.gap_max_m, c.gaps)
        self._margins = rng.uniform(0.0, c.edge_margin_max_m, c.gaps)
        self._scene = GapScene(
            float(self._widths[0]),
            scene_ss,
            edge_margin_m=float(self._margins[0]),
            centroid_noise_px=c.centroid_noise_px,
            frames_per_look=c.frames_per_look,
            stride_params=StrideParams(reach_fraction=c.stride_reach_fraction),
        )
        self._gap = 0
        self._done = False
        return self._next_gap(), self._info()

    def step(self, action):
        """Give up (0) or stride (1) at this gap; returns (observation, reward, terminated,
        truncated, info), ``info["success"]`` whether the foot landed (None without a stride)."""
        if self._done:
            raise RuntimeError("the episode has ended: call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (give up) or 1 (stride), got {action!r}")
        success = self._scene.attempt_stride() if int(action) == 1 else None
        reward = 0.0 if success is None else (1.0 if success else -1.0)
        self._gap += 1
        terminated = self._gap >= self.config.gaps
        self._done = terminated
        info = {"success": success}
        if terminated:
            return np.array(self.observation_space.low), reward, True, False, info
        obs = self._next_gap()
        return obs, reward, False, False, {**self._info(), **info}

    def render(self):
        """The side view as an RGB array (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or self._scene is None:
            return None
        return _side_view(self._scene)


class GapCXAgent:
    """The passable neuron as an agent of :class:`GapEnv`: the PB and the neuron decide, a
    silent decision is sometimes explored, Eq. 3 learns from the reward.

    Parameters
    ----------
    model : MultiOutputModel, optional
        A model with a neuron ``passable`` (default: a fresh one for the env's config,
        seeded as ``run_gap_robot`` seeds it; made at the first :meth:`act` after a reset).
    learn : bool
        Apply Eq. 3 and explore (False: a frozen neuron).
    """

    def __init__(self, model=None, *, learn: bool = True) -> None:
        self.model = model
        self.learn = learn
        self._decision = None

    def act(self, observation, info: dict, env: GapEnv) -> int:
        """Stride if the neuron fires or a silent decision is explored, else give up."""
        from cx_bodysize.model import MultiOutputModel
        from robot_bridge.experiments.gap_robot import PASSABLE

        if self.model is None:
            self.model = MultiOutputModel(
                (PASSABLE,),
                plasticity=env.config.plasticity,
                seed=np.random.default_rng(env.model_seed_sequence),
            )
        if not observation[4]:
            self._decision = None
            return 0
        d = self.model.decide(float(observation[0]), float(observation[1]))
        self._fired = bool(d.fired[PASSABLE])
        self._decision = d
        explore = self.learn and not self._fired and self.model.draw_explore(PASSABLE)
        return int(self._fired or explore)

    def observe(self, reward: float, info: dict) -> Any:
        """Learn from the outcome of the last action (Eq. 3); returns the Outcome or None."""
        from robot_bridge.experiments.gap_robot import PASSABLE

        if self._decision is None or not self.learn:
            return None
        success = info["success"]
        return self.model.learn(
            PASSABLE, self._decision, attempted=success is not None, success=success
        )


def register_envs() -> None:
    """Register :class:`CatchEnv` as ``cx_bodysize/Catch-v0`` and :class:`GapEnv` as
    ``cx_bodysize/GapCross-v0`` (idempotent)."""
    gym = _gym()
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="robot_bridge.envs:CatchEnv")
    if GAP_ENV_ID not in gym.registry:
        gym.register(id=GAP_ENV_ID, entry_point="robot_bridge.envs:GapEnv")


register_envs()
