"""The gap crossing task: a gap the robot steps across, or not (the fly's gap climbing).

:class:`GapEnv` (``cx_bodysize/GapCross-v0``) is the robot at a gap, the env the experiment
``gap_robot`` runs: one step per gap; the observation the far edge's parallax ``(alpha,
beta, E_m, mark_px, usable)`` (the mark's image size crouched); the action ``0`` give up,
``1`` stride (the neuron fired) or ``2`` stride to explore; the reward +1 when the foot
lands on the far floor and -1 when it drops into the gap. The gaps (widths and edge
margins) are drawn from the seed as the experiment draws them. ``phases=("learn",
"test")`` presents the experiment's test grid after the learning gaps, on the same scene
(``info["phase"]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from cx_bodysize.plasticity import PlasticityParams
from cx_bodysize.validation import Validated, param, renamed
from robot_bridge.agent import option_of
from robot_bridge.tasks.base import (
    HasBody,
    HasPlasticity,
    TaskEnv,
    network_angles,
    observation_vector,
)
from robot_bridge.tasks.catch import MAX_DECISIONS, MAX_TEST_POINTS

__all__ = ["GAPS", "GAP_ENV_ID", "GapEnv", "GapRobotConfig", "gap_streams"]

#: The id of :class:`GapEnv` in Gymnasium's registry.
GAP_ENV_ID = "cx_bodysize/GapCross-v0"
#: Gaps of the learning phase by default (``GapRobotConfig.gaps``; the registered env's
#: ``max_episode_steps``).
GAPS = 240
_PHASES = ("learn", "test")


@renamed
@dataclass(frozen=True)
class GapRobotConfig(HasPlasticity, HasBody, Validated):
    """The robot's gap crossing.

    Attributes
    ----------
    gaps : int, in [1, 100000]
        Gaps of the learning phase, one decision each.
    gap_min_m, gap_max_m : float, m
        The learning gaps' widths are uniform in this range; ``gap_max_m`` at most 0.5 m
        (the mark must stay in the camera's view at the robot's feet and far away).
    edge_margin_max_m : float, m, in [0, 0.05]
        The robot stops uniformly 0 to this far short of the near edge.
    plasticity : PlasticityParams
        Eq. 3 for the passable neuron (``[config.plasticity]``): ``delta_v_th`` 0.05 mV (at
        the boundary 0.1 mV moves it by about 1.2 cm, the whole tolerance;
        docs/multiple_outputs.md); ``v_th_init`` 1 mV, the innate V_th: the untrained
        neuron fires for every gap of the default range (a test checks it), as the paper's
        V_th = 0 makes the untrained robot reach for every ball; ``explore_prob`` 0.3, the
        probability of a stride after a silent decision. The flat keys of before are read
        for a release (:class:`~robot_bridge.tasks.base.HasPlasticity`).
    centroid_noise_px : float, px, >= 0
        Camera noise on the mark's image centre.
    quantise : bool
        The camera sees the pixel grid (``CatchConfig.quantise``); on by default.
    frames_per_look : int, in [1, 100]
        Frames averaged for each elevation.
    test_max_m, test_step_m : float, m
        The frozen test's widths: 0 to ``test_max_m`` in steps of ``test_step_m``.
    test_repeats : int, in [1, 1000]
        Approaches of each test width; the test's approaches (widths x repeats) are at most
        ``MAX_TEST_POINTS`` (100,000).
    stride_reach_fraction : float, in (0, 1)
        The stride's length: the swing leg's hip-to-ankle distance at its farthest point,
        as a fraction of the straight leg (:class:`~robot_bridge.stride.StrideParams`);
        0.97 by default, less for a shorter stride (the same brain on another body).
    adopt_tolerance : float, > 0
        ``within_tolerance``: the learned largest gap within this fraction of the true one.
    init_model : str
        A ``model.json`` of a :class:`~cx_bodysize.model.MultiOutputModel` with a neuron
        ``passable`` to go on training; empty for a fresh neuron with V_th = 0.
    body : str
        The robot (`robot_bridge.bodies.load_body`: a name or a description file); it
        needs a ``step`` program.
    """

    gaps: int = param(GAPS, ge=1, le=MAX_DECISIONS)
    gap_min_m: float = param(0.0, ge=0)  # m
    gap_max_m: float = param(0.25, gt=0, le=0.5)  # m
    edge_margin_max_m: float = param(0.01, ge=0, le=0.05)  # m
    plasticity: PlasticityParams = field(
        default_factory=partial(PlasticityParams, delta_v_th=0.05, v_th_init=1.0, explore_prob=0.3)
    )
    centroid_noise_px: float = param(0.5, ge=0)  # px
    quantise: bool = True
    frames_per_look: int = param(4, ge=1, le=100)
    test_max_m: float = param(0.24, gt=0, le=0.5)  # m
    test_step_m: float = param(0.01, gt=0)  # m
    test_repeats: int = param(4, ge=1, le=1000)
    stride_reach_fraction: float = param(0.97, gt=0, lt=1)
    adopt_tolerance: float = param(0.10, gt=0)
    init_model: str = ""
    body: str = "darwin_op2"

    task = "gap crossing"
    needs = ("stand", "parallax", "step")

    def _check(self) -> None:
        if self.gap_min_m >= self.gap_max_m:
            raise self.fail(
                "needs gap_min_m < gap_max_m, got "
                f"gap_min_m={self.gap_min_m!r}, gap_max_m={self.gap_max_m!r}"
            )
        if self.test_step_m > self.test_max_m:
            raise self.fail(
                "needs test_step_m <= test_max_m, got "
                f"test_step_m={self.test_step_m!r}, test_max_m={self.test_max_m!r}"
            )
        widths = math.floor(self.test_max_m / self.test_step_m + 1e-9) + 1
        if widths * self.test_repeats > MAX_TEST_POINTS:
            raise self.fail(
                f"has a test of {widths * self.test_repeats:,} approaches ({widths:,} widths, "
                f"0 to test_max_m={self.test_max_m!r} in steps of test_step_m="
                f"{self.test_step_m!r}, x {self.test_repeats} test_repeats); "
                f"at most {MAX_TEST_POINTS:,}"
            )

    @property
    def test_widths(self) -> np.ndarray:
        """The frozen test's gap widths, m."""
        n = int(math.floor(self.test_max_m / self.test_step_m + 1e-9))
        return np.round(np.arange(n + 1) * self.test_step_m, 6)


def gap_streams(seed: int):
    """The gaps', the scene's, the model's and the test grid's seed sequences of a seed."""
    gaps_ss, scene_ss, model_ss, test_ss = np.random.SeedSequence([int(seed), 0x6A9]).spawn(4)
    return gaps_ss, scene_ss, model_ss, test_ss


class GapEnv(TaskEnv):
    """The robot at a gap as a Gymnasium environment (see the module's docstring).

    Parameters
    ----------
    config : GapRobotConfig, optional
        The gaps, the camera noise and the stride (default ``GapRobotConfig()``).
    render_mode : {None, "rgb_array"}
        ``"rgb_array"`` renders the side view (`robot_bridge.viz.draw`).
    phases : tuple of {"learn", "test"}
        The phases an episode presents, in order (default the learning gaps only).
    """

    def __init__(self, config=None, render_mode: str | None = None, *, phases=("learn",)):
        self.config = GapRobotConfig() if config is None else config
        if not isinstance(self.config, GapRobotConfig):
            raise TypeError(f"config must be a GapRobotConfig, got {config!r}")
        phases = tuple(phases)
        if not phases or any(p not in _PHASES for p in phases) or len(set(phases)) < len(phases):
            raise ValueError(f"phases must be distinct names of {_PHASES}, got {phases!r}")
        self.phases = phases
        self._init_spaces(1, render_mode, self.config.robot_body.camera.height_px)

    def _observe(self) -> np.ndarray:
        phase, i, w, m = self._gaps[self._gap]
        scene = self.scene
        scene.set_gap(float(w), float(m))
        self._info = {
            "phase": phase,
            "trial": i,
            "gap": self._gap,
            "gap_m": scene.gap_m,  # ground truth, for the record only
            "edge_margin_m": scene.edge_margin_m,
            "mark_distance_m": scene.mark_distance_m,  # ground truth, for the record only
            "t_start_s": scene.time_s,
        }
        alpha, beta, E = scene.acquire_parallax()
        angles = network_angles(alpha, beta)
        self._info.update(
            alpha_signed=alpha,
            beta_signed=beta,
            E_m=E,
            usable=angles is not None,
            t_decide_s=scene.time_s,
        )
        return observation_vector(angles, E, scene.last_size_px, scene.camera_params.height_px)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The first gap, the robot standing at its edge; returns (observation, info)."""
        from robot_bridge.stride import GapScene, StrideParams

        s = self._seed(seed, options)
        self.seed_value = s
        c = self.config
        gaps_ss, scene_ss, self.model_seed_sequence, test_ss = gap_streams(s)
        rng = np.random.default_rng(gaps_ss)
        widths = rng.uniform(c.gap_min_m, c.gap_max_m, c.gaps)
        margins = rng.uniform(0.0, c.edge_margin_max_m, c.gaps)
        test_w = np.repeat(c.test_widths, c.test_repeats)
        test_m = np.random.default_rng(test_ss).uniform(0.0, c.edge_margin_max_m, test_w.size)
        by_phase = {"learn": (widths, margins), "test": (test_w, test_m)}
        self._gaps = [
            (p, i, w, m)
            for p in self.phases
            for i, (w, m) in enumerate(zip(*by_phase[p], strict=True))
        ]
        self.learn_widths_m = widths
        self.scene = GapScene(
            float(widths[0]),
            scene_ss,
            edge_margin_m=float(margins[0]),
            centroid_noise_px=c.centroid_noise_px,
            frames_per_look=c.frames_per_look,
            stride_params=StrideParams(reach_fraction=c.stride_reach_fraction),
            body=c.robot_body,
        )
        self._gap = 0
        self._done = False
        return self._observe(), dict(self._info)

    def step(self, action):
        """Give up (0) or stride (1, 2) at this gap; returns (observation, reward,
        terminated, truncated, info), ``info["success"]`` whether the foot landed (None
        without a stride)."""
        self._check_action(action)
        option, _ = option_of(int(action))
        success = self.scene.attempt_stride() if option is not None else None
        done = {"success": success, "t_stop_s": self.scene.time_s}
        reward = 0.0 if success is None else (1.0 if success else -1.0)
        self._gap += 1
        terminated = self._gap >= len(self._gaps)
        self._done = terminated
        if terminated:
            return np.array(self.observation_space.low), reward, True, False, done
        obs = self._observe()
        return obs, reward, False, False, {**self._info, **done}
