"""The catch task: balls to reach, after 0 or more steps (paper Fig. 5, 8; the n-step plan).

:class:`ReachTrial` is a trial's senses and motor programs on a :class:`~robot_bridge.
CatchScene`; :class:`CatchEnv` (``cx_bodysize/Catch-v0``) is the protocol around it, the
one that the experiments ``catch`` and ``plan`` run:

observation
    ``(alpha, beta, E_m, ball_px, usable)``: the unsigned elevation angles standing and
    crouched from the displacement direction (rad), the baseline (m), the ball's image size
    standing (px) and whether the parallax is usable.
action
    ``Discrete(1 + 2 M)`` for the M plans ``steps`` (one, ``(0,)``, for the catch):
    ``0`` approach (a give-up), ``1 + 2 i`` walk ``steps[i]`` and reach (after a miss, stay
    and decide again), ``2 + 2 i`` the same to explore (after a miss where it stood, walk
    on as after a give-up).
reward
    +1 for a catch, -1 for a miss, 0 for an approach.

An episode is the whole protocol: it terminates when every ball is caught and is truncated
after ``max_trials`` decisions. ``reset(seed=...)`` seeds the balls, the scene and the
camera as the experiment does; ``options`` may give ``distances`` (the balls, m) and
``scene_seed`` (a :class:`numpy.random.SeedSequence`) for a protocol's other phases. With
``switch_tool_at_ball`` the tool changes after that many balls (``info["switch"]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from cx_bodysize.plasticity import PlasticityParams
from cx_bodysize.validation import Validated, param, renamed
from robot_bridge.agent import option_of
from robot_bridge.scene import CatchScene
from robot_bridge.tasks.base import (
    HasBody,
    HasPlasticity,
    TaskEnv,
    network_angles,
    observation_vector,
)

__all__ = [
    "CatchConfig",
    "CatchEnv",
    "ENV_ID",
    "LoopParams",
    "MAX_TRIALS",
    "ReachTrial",
    "RobotConfig",
    "ball_sequence",
    "catch_streams",
]

#: The id of :class:`CatchEnv` in Gymnasium's registry.
ENV_ID = "cx_bodysize/Catch-v0"
#: Decisions in an episode by default (``CatchConfig.max_trials``; the registered env's
#: ``max_episode_steps``).
MAX_TRIALS = 300
#: Bounds of the robot configs, checked before any work (a run's work grows with each):
#: balls, decisions in all (``max_trials``), steps of one approach, and the points of a
#: frozen test (the catch's test grid, the gap robot's widths x repeats).
MAX_BALLS = 10_000
MAX_DECISIONS = 100_000
MAX_STEPS = 1000
MAX_TEST_POINTS = 100_000


@dataclass(frozen=True)
class LoopParams(Validated):
    """Sizes of the closed loop's actions.

    Attributes
    ----------
    min_ball_px : float, px
        The paper's pre-filter: a ball image smaller than this is "too far" and the robot
        approaches without a parallax decision. 24 px is the ball's size at about 0.72 m from
        the toes standing, where k = D/E is just past the network's k_max = 5.45 (measured
        in docs/robot.md): a smaller ball is out of the network's range anyway, so a
        decision there would be a wasted trial.
    far_approach_steps : int
        Steps of the pre-filter approach (the paper: five).
    give_up_steps : int
        Steps after a silent decision while the ball looks far (smaller than
        ``near_ball_px``). Six steps are 15 cm, +-1.8 cm at three standard deviations of
        the 10% step noise.
    near_ball_px : float, px
        A ball image at least this large (standing) looks near: nearer than about 0.5 m
        from the toes, beyond the reach of every tool up to 0.2 m (both measured in
        docs/robot.md). Near, the robot approaches in ``near_give_up_steps``
        and explores; far, it approaches in ``give_up_steps`` and never explores (an
        attempt there can only fail).
    near_give_up_steps : int
        Steps after a silent decision (or a failed exploratory attempt) while the ball
        looks near: one step (2.5 cm) tests the reach boundary every 2.5 cm of the
        approach. Chosen on the tuning seeds 0-9 (docs/model.md, "Closed loop").
    after_failure_steps : int
        Steps after a failed attempt of a fired decision ("firing and not taken"); a
        failed exploratory attempt is followed by the give-up approach. 0, the default, makes the
        robot decide again from where it stands, so V_th keeps rising while the neuron
        still fires for a ball out of reach; walking on after a failure instead leaves
        V_th lagging behind the approach, and after ten balls it has not settled
        (measured: docs/model.md, "Closed loop").
    max_blind_moves : int
        Approaches in a row with the ball out of view before the trial is abandoned.

    Notes
    -----
    Every count of steps or moves here is at most ``MAX_STEPS`` (1000).
    """

    min_ball_px: float = param(24.0, ge=0)  # px
    far_approach_steps: int = param(5, ge=1, le=MAX_STEPS)
    give_up_steps: int = param(6, ge=1, le=MAX_STEPS)
    near_ball_px: float = param(31.0, ge=0)  # px
    near_give_up_steps: int = param(1, ge=1, le=MAX_STEPS)
    after_failure_steps: int = param(0, ge=0, le=MAX_STEPS)
    max_blind_moves: int = param(5, ge=1, le=MAX_STEPS)


@renamed
@dataclass(frozen=True)
class RobotConfig(HasPlasticity, HasBody, Validated):
    """The fields every robot learning experiment has.

    Attributes
    ----------
    tool_length_m : float, m, in [0, 0.2]
        0.12 with the paper's tool, 0 without.
    body : str
        The robot: a shipped body's name (``darwin_op2``, ``robotis_op3``; see
        ``robot_bridge.bodies.body_names``) or a description file's path
        (docs/bodies.md). A run's ``config.toml`` records its description.
    balls : int, in [1, 10000]
        Balls to present (paper: 10).
    plasticity : PlasticityParams
        Eq. 3 (``[config.plasticity]``): ``delta_v_th`` 0.1 mV (the catch's own is
        :class:`CatchConfig`'s), ``v_th_init`` 0 mV (the paper's start), and
        ``explore_prob`` 0.5, the probability of an exploratory attempt after a silent
        decision while the ball looks near (far balls are never explored, see
        ``LoopParams.near_ball_px``), chosen on the tuning seeds 0-9 (docs/model.md,
        "Closed loop"). The flat keys of before (``delta_v_th``, ``explore_prob``) are
        read for a release (:class:`~robot_bridge.tasks.base.HasPlasticity`).
    loop : LoopParams
        The closed loop's action sizes (pre-filter, approach steps).
    """

    tool_length_m: float = param(0.12, ge=0, le=0.2)  # m
    body: str = "darwin_op2"
    balls: int = param(10, ge=1, le=MAX_BALLS)
    plasticity: PlasticityParams = field(
        default_factory=partial(PlasticityParams, delta_v_th=0.1, explore_prob=0.5)
    )
    loop: LoopParams = field(default_factory=LoopParams)

    task = "the catch"
    needs = ("stand", "parallax", "reach", "walk|drive")
    renamed = {
        "delta_v_th": "plasticity.delta_v_th",
        "explore_prob": "plasticity.explore_prob",
    }
    implicit = {"plasticity.v_th_init": 0.0}

    @property
    def label(self) -> str:
        """``"tool"`` or ``"no_tool"``."""
        return "tool" if self.tool_length_m > 0 else "no_tool"


@renamed
@dataclass(frozen=True)
class CatchConfig(RobotConfig):
    """A catch experiment.

    Attributes
    ----------
    tool_length_m : float, m, in [0, 0.2]
        0.12 with the paper's tool, 0 without.
    balls : int, in [1, 10000]
        Balls to present (paper: 10).
    plasticity : PlasticityParams
        Eq. 3 (``[config.plasticity]``): ``delta_v_th`` 0.05 mV, our reading of the paper's
        step (docs/reproduction.md), chosen on the tuning seeds 0-9 (docs/model.md, "Eq. 3's
        step"; what one step moves the learned reach by is measured in
        docs/reproduction.md, "Where we differ, and why"); ``v_th_init`` 0 mV and
        ``explore_prob`` 0.5 as in :class:`RobotConfig`.
    loop : LoopParams
        The closed loop's action sizes.
    max_trials : int, in [1, 100000]
        Trials allowed in all; the run stops there even if balls remain.
    d_min_m, d_max_m : float, m
        Range of ball distances from the toes when a ball appears.
    centroid_noise_px : float, px
        Camera noise on the ball's image centre (the standard deviation of a Gaussian):
        0.5 px by default, a realistic camera; 0 is the noise-free camera of 0.2.0's
        default, an option.
    quantise : bool
        The camera sees the pixel grid (``CameraParams.quantise``): the ball's centre and
        size come from its lit pixels, then the noise is added. On by default, a realistic
        camera; ``quantise = false`` with ``centroid_noise_px = 0`` is the ideal camera.
        It sets the body's ``[camera] quantise``.
    step_noise : float
        Relative step-length noise of the approach.
    frames_per_look : int, in [1, 100]
        Camera frames averaged for each elevation of a parallax acquisition
        (``CatchScene.frames_per_look``).
    test_lo_m, test_hi_m, test_step_m, test_exclusion_m : float, m
        The test grid of the frozen model, and the band around the true reach left out; the
        grid has at most ``MAX_TEST_POINTS`` (100,000) points.
    init_model : str
        A ``model.json`` to go on training (e.g. one trained with the tool, now without
        it); empty for a fresh model with V_th = 0.
    switch_tool_at_ball : int
        After this many balls the robot's tool changes to ``switch_tool_length_m`` and
        learning goes on (0: no change): tool adoption when a tool is given, the reverse
        when it is taken away.
    switch_tool_length_m : float, m, in [0, 0.2]
        The tool after the change.
    adopt_tolerance : float
        The learned reach counts as adopted once it is within this fraction of the new
        body's true reach (``trials_to_adopt`` in the summary).
    """

    plasticity: PlasticityParams = field(
        default_factory=partial(PlasticityParams, delta_v_th=0.05, explore_prob=0.5)
    )
    max_trials: int = param(MAX_TRIALS, ge=1, le=MAX_DECISIONS)
    d_min_m: float = param(0.4, gt=0.05)  # m
    d_max_m: float = param(1.5, gt=0.05, le=5.0)  # m
    centroid_noise_px: float = param(0.5, ge=0)  # px
    quantise: bool = True
    step_noise: float = param(0.10, ge=0, le=1)
    frames_per_look: int = param(4, ge=1, le=100)
    test_lo_m: float = param(0.1, gt=0)  # m
    test_hi_m: float = param(0.8, gt=0, le=5.0)  # m
    test_step_m: float = param(0.01, gt=0)  # m
    test_exclusion_m: float = param(0.02, ge=0)  # m
    init_model: str = ""
    switch_tool_at_ball: int = param(0, ge=0)
    switch_tool_length_m: float = param(0.12, ge=0, le=0.2)  # m
    adopt_tolerance: float = param(0.10, gt=0)

    def _check(self) -> None:
        if self.switch_tool_at_ball and self.switch_tool_at_ball >= self.balls:
            raise self.fail(
                f"needs switch_tool_at_ball < balls, got switch_tool_at_ball={self.switch_tool_at_ball!r}, "
                f"balls={self.balls!r}"
            )
        if not self.d_min_m <= self.d_max_m:
            raise self.fail(
                f"needs d_min_m <= d_max_m, got d_min_m={self.d_min_m!r}, d_max_m={self.d_max_m!r}"
            )
        if not self.test_lo_m < self.test_hi_m:
            raise self.fail(
                f"needs test_lo_m < test_hi_m, got test_lo_m={self.test_lo_m!r}, "
                f"test_hi_m={self.test_hi_m!r}"
            )
        if self.test_step_m > self.test_hi_m - self.test_lo_m:
            raise self.fail(
                f"needs test_step_m within the test range, got test_step_m={self.test_step_m!r}"
            )
        # as many as np.arange(lo, hi + 1e-9, step) gives (evaluate_model's grid)
        points = math.ceil((self.test_hi_m + 1e-9 - self.test_lo_m) / self.test_step_m)
        if points > MAX_TEST_POINTS:
            raise self.fail(
                f"has a test grid of {points:,} points (test_lo_m={self.test_lo_m!r} to "
                f"test_hi_m={self.test_hi_m!r} in steps of test_step_m={self.test_step_m!r}); "
                f"at most {MAX_TEST_POINTS:,}"
            )


def ball_sequence(seed: int, n: int, d_min_m: float, d_max_m: float) -> np.ndarray:
    """Distances (m) of the balls in order of appearance; independent of the tool."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xBA11]))
    return rng.uniform(d_min_m, d_max_m, n)


def catch_streams(seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """The scene's and the model's seed sequences of a catch run's seed."""
    scene_ss, model_ss = np.random.SeedSequence([int(seed), 0xC47C]).spawn(2)
    return scene_ss, model_ss


class ReachTrial:
    """The senses and motor programs of a reach trial on a scene.

    Parameters
    ----------
    scene : CatchScene
    params : LoopParams
        The sizes of the approaches.
    steps : tuple of int
        The steps walked before the reach of each option.
    """

    def __init__(self, scene: CatchScene, params: LoopParams, steps=(0,)) -> None:
        self.scene = scene
        self.params = params
        self.steps = tuple(steps)
        self.ball = 0
        self._ball_px = float("nan")
        self._usable = False

    def _prefilter(self) -> bool:
        """Approach while the ball looks too small; False if it stays out of view."""
        blind = 0
        while True:
            if self.scene.posture_name != "stand":
                self.scene.stand()
            det = self.scene.look()
            if not det.visible:
                blind += 1
                if blind > self.params.max_blind_moves:
                    return False
                self.scene.approach(1)
                continue
            if det.size_px >= self.params.min_ball_px:
                self._ball_px = det.size_px
                return True
            self.scene.approach(self.params.far_approach_steps)

    def near(self) -> bool:
        """Whether the ball looked near at the last look (``LoopParams.near_ball_px``)."""
        return self._ball_px >= self.params.near_ball_px

    def _give_up_steps(self) -> int:
        return self.params.near_give_up_steps if self.near() else self.params.give_up_steps

    def observe(self) -> tuple[np.ndarray, dict]:
        """Approach while the ball looks too small, then stand and look, crouch and look:
        the observation and its info.

        Raises
        ------
        RuntimeError
            If the ball cannot be seen any more (it was lost), so no trial is possible.
        """
        scene = self.scene
        t0 = scene.time_s
        if not self._prefilter():
            raise RuntimeError(f"ball {self.ball} is out of view; the trial cannot be run")
        alpha, beta, E = scene.acquire_parallax()
        angles = network_angles(alpha, beta)
        self._usable = angles is not None
        info = {
            "ball": self.ball,
            "near": self.near(),
            "usable": self._usable,
            "alpha_signed": alpha,
            "beta_signed": beta,
            "E_m": E,
            "ball_px": self._ball_px,
            "distance_m": scene.ball_distance_m,  # ground truth, for the record only
            "t_start_s": t0,
            "t_decide_s": scene.time_s,
        }
        obs = observation_vector(angles, E, self._ball_px, scene.camera_params.height_px)
        return obs, info

    def execute(self, action: int) -> dict:
        """Run the motor program of ``action`` (see the module's docstring): the camera's
        judgement (``success``, None for an approach), the steps walked before the reach
        and the distance they covered, and the state after it."""
        scene = self.scene
        option, explore = option_of(action)
        if not self._usable:
            option = None  # nothing to reach for: the ball gives no parallax
        n, walked, success = 0, 0.0, None
        if option is None:
            scene.approach(self._give_up_steps())
        else:
            n = self.steps[option]
            walked = scene.approach(n) if n else 0.0
            success = scene.attempt_catch()
            if success:
                self.ball += 1
            elif not explore:
                if self.params.after_failure_steps:
                    scene.approach(self.params.after_failure_steps)
            elif n == 0:  # a failed exploration where it stood: the give-up was right
                scene.approach(self._give_up_steps())
        return {
            "success": success,
            "action_taken": 0 if option is None else int(action),
            "plan_steps": n,
            "walked_m": walked,
            "t_stop_s": scene.time_s,
            "robot_x_m": float(scene.robot.toe_x()),
            "ball_x_m": float(scene.world.ball.position.x),
            "tool_length_m": scene.params.tool_length_m,
        }


class CatchEnv(TaskEnv):
    """The catch protocol as a Gymnasium environment (see the module's docstring).

    Parameters
    ----------
    config : CatchConfig, optional
        The protocol: the tool, the balls, the noise, ``max_trials``, ``loop``, a tool
        switch (default ``CatchConfig()``, the 12 cm tool). A ``PlanConfig`` gives the plans
        of 0 to ``plan_steps`` steps.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"`` renders the side view (`robot_bridge.viz.draw`).
    steps : sequence of int, optional
        The steps of each plan (default ``(0,)``, or those of a ``PlanConfig``).
    """

    option_keys = ("distances", "scene_seed")

    def __init__(self, config=None, render_mode: str | None = None, *, steps=None) -> None:
        self.config = CatchConfig() if config is None else config
        if not isinstance(self.config, CatchConfig):
            raise TypeError(f"config must be a CatchConfig, got {config!r}")
        if steps is None:
            plan = getattr(self.config, "plan_steps", None)
            steps = (0,) if plan is None else tuple(range(plan + 1))
        self.steps = tuple(steps)
        self._init_spaces(len(self.steps), render_mode, self.config.robot_body.camera.height_px)
        self.trial_runner: ReachTrial | None = None
        self.trial = 0

    @property
    def ball(self) -> int:
        """The balls caught in this episode."""
        return self.trial_runner.ball

    @property
    def distances(self) -> np.ndarray:
        """The episode's balls: their distances from the toes when each appears, m."""
        return self._distances

    def _observe(self) -> np.ndarray:
        obs, info = self.trial_runner.observe()
        self._info = {**info, "trial": self.trial}
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start the protocol: the first ball, the robot standing; returns (observation, info)."""
        s = self._seed(seed, options)
        options = options or {}
        c = self.config
        self.seed_value = s
        scene_ss, self.model_seed_sequence = catch_streams(s)
        scene_ss = options.get("scene_seed", scene_ss)
        if not isinstance(scene_ss, np.random.SeedSequence):
            raise TypeError(f"options['scene_seed'] must be a SeedSequence, got {scene_ss!r}")
        distances = options.get("distances")
        if distances is None:
            distances = ball_sequence(s, c.balls, c.d_min_m, c.d_max_m)
        self._distances = np.asarray(distances, dtype=float)
        if self._distances.ndim != 1 or self._distances.size == 0:
            raise ValueError(
                f"options['distances'] must be balls' distances (m), got {distances!r}"
            )
        self.scene = CatchScene.from_config(c, self._distances[0], scene_ss)
        self.trial_runner = ReachTrial(self.scene, c.loop, self.steps)
        self.trial = 0
        self.switch = None
        self._done = False
        return self._observe(), dict(self._info)

    def _switch_tool(self) -> dict:
        """The tool changes: the same robot, another arm; learning goes on."""
        c, runner = self.config, self.trial_runner
        switch = {
            "at_ball": runner.ball,
            "at_trial": self.trial,
            "tool_before_m": self.scene.params.tool_length_m,
            "tool_after_m": c.switch_tool_length_m,
            "true_reach_before_m": self.scene.true_reach_m(),
        }
        self.scene = CatchScene.from_config(
            c,
            self._distances[runner.ball],
            np.random.SeedSequence([int(self.seed_value), 0x5A17]),
            tool_length_m=c.switch_tool_length_m,
        )
        runner.scene = self.scene
        return switch

    def step(self, action):
        """Run the motor program of ``action``; returns (observation, reward, terminated,
        truncated, info), ``info["success"]`` the camera's judgement of a reach."""
        self._check_action(action)
        runner = self.trial_runner
        ball_before = runner.ball
        done = runner.execute(int(action))
        self.trial += 1
        success = done["success"]
        reward = 0.0 if success is None else (1.0 if success else -1.0)
        balls = self._distances.size
        terminated = runner.ball >= balls
        if runner.ball > ball_before and not terminated:
            c = self.config
            if c.switch_tool_at_ball and runner.ball == c.switch_tool_at_ball:
                self.switch = done["switch"] = self._switch_tool()
            else:
                self.scene.stand()
                self.scene.place_ball(float(self._distances[runner.ball]))
        truncated = not terminated and self.trial >= self.config.max_trials
        self._done = terminated or truncated
        if self._done:
            obs = np.array(self.observation_space.low)
            return obs, reward, terminated, truncated, {**done, "ball": runner.ball}
        obs = self._observe()
        return obs, reward, terminated, truncated, {**self._info, **done}
