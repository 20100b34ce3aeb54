"""The closed loop of a catch trial: sense -> brain -> act -> outcome -> learn.

One trial is one parallax decision and the action it leads to (the paper's 40 and 50
trials count these)::

    look (stand)   ball image smaller than ``min_ball_px``?  -> approach five steps, no trial
    acquire        stand/look (alpha), crouch/look (beta), E from proprioception
    decide         BodySizeModel.decide(alpha, beta): fire = "reachable"
    act            fired (or exploring): attempt_catch(), judged by the camera
                   silent: approach ``give_up_steps`` steps, then a new acquisition
                   failed attempt: try again from where it stands (``after_failure_steps``)
    learn          Eq. 3 on the outcome the camera saw

The transfer functions between robot and network are here and only here: the camera's
elevation angles become the network's alpha and beta (already done by ``CatchScene``),
and the network's spike (fire or not) becomes a motor program.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

from cx_bodysize.model import BodySizeModel
from cx_bodysize.plasticity import Outcome, classify
from cx_bodysize.validation import Validated, param

__all__ = [
    "Action",
    "LoopParams",
    "CatchLoop",
    "PlanLoop",
    "Observation",
    "TRIAL_COLUMNS",
    "PLAN_BASE_COLUMNS",
    "network_angles",
    "plan_columns",
]

#: Columns of a trial row (trials.csv): the trial and ball (0-based), the true toe-to-ball
#: distance (m, for the record only), the angles alpha and beta (rad) and the baseline E
#: (m) the camera measured, the PB's k and Eq. 1's, whether the decision neuron fired,
#: whether it explored, whether an attempt was made and took the ball, the Outcome value,
#: V_th after the trial (mV), the toes' and the ball's positions (m), the tool (m), and the
#: scene times (s) at the start and at the end of the trial.
TRIAL_COLUMNS = (
    "trial",
    "ball",
    "distance_m",
    "alpha",
    "beta",
    "E_m",
    "k",
    "k_eq1",
    "fired",
    "explore",
    "attempted",
    "success",
    "outcome",
    "v_th",
    "robot_x_m",
    "ball_x_m",
    "tool_length_m",
    "t_start_s",
    "t_stop_s",
)


class Action(IntEnum):
    """The motor programs a decision leads to."""

    #: Walk on (a give-up): the give-up steps, near or far.
    APPROACH = 0
    #: Reach; after a miss, stay and decide again (the neuron fired).
    REACH = 1
    #: Reach to explore; after a miss, walk on as after a give-up (the neuron was silent).
    EXPLORE = 2


class Observation(NamedTuple):
    """What the robot senses for one decision.

    Attributes
    ----------
    alpha, beta : float, rad
        The camera's signed angles from the displacement direction (NaN if not visible).
    E_m : float, m
        The baseline.
    ball_px : float, px
        The ball's image size, standing.
    angles : tuple of float or None
        The network's inputs (unsigned, rad), None without usable parallax.
    near : bool
        Whether the ball looks near (``LoopParams.near_ball_px``).
    distance_m : float, m
        The true distance from the toes (ground truth, for the record only).
    t_start_s : float, s
        Scene time when the observation started.
    """

    alpha: float
    beta: float
    E_m: float
    ball_px: float
    angles: tuple | None
    near: bool
    distance_m: float
    t_start_s: float


def network_angles(alpha: float, beta: float) -> tuple[float, float] | None:
    """The PB network's inputs from the camera's signed angles, or None if unusable.

    ``CatchScene.acquire_parallax`` measures the ball's direction from the displacement
    direction with a sign (which side of the displacement line the ball is on). For a ball
    close to the feet (under about 13 cm) it lies on the far side of that line and both
    angles are negative; the triangle of Eq. 1 is the same, mirrored, so the network takes
    the unsigned angles. Angles of opposite sign, non-finite, or with abs(beta) <=
    abs(alpha) give no parallax. All angles are in rad.
    """
    if not (math.isfinite(alpha) and math.isfinite(beta)) or alpha * beta <= 0:
        return None
    a, b = abs(alpha), abs(beta)
    if not 0 < a < b < math.pi:
        return None
    return a, b


@dataclass(frozen=True)
class LoopParams(Validated):
    """Sizes of the closed loop's actions.

    Attributes
    ----------
    min_ball_px : float, px
        The paper's pre-filter: a ball image smaller than this is "too far" and the robot
        approaches without a parallax decision. 24 px is the ball's size at about 0.72 m
        standing, where k = D/E reaches the network's k_max = 5.45: a smaller ball is out
        of the network's range anyway, so a decision there would be a wasted trial.
    far_approach_steps : int
        Steps of the pre-filter approach (the paper: five).
    give_up_steps : int
        Steps after a silent decision while the ball looks far (smaller than
        ``near_ball_px``). Six steps are 15 cm, +-1.8 cm at three standard deviations of
        the 10% step noise.
    near_ball_px : float, px
        A ball image at least this large (standing) looks near: about 0.5 m, beyond the
        reach of every tool up to 0.2 m. Near, the robot approaches in ``near_give_up_steps``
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
    """

    min_ball_px: float = param(24.0, ge=0)  # px
    far_approach_steps: int = param(5, ge=1)
    give_up_steps: int = param(6, ge=1)
    near_ball_px: float = param(31.0, ge=0)  # px
    near_give_up_steps: int = param(1, ge=1)
    after_failure_steps: int = param(0, ge=0)
    max_blind_moves: int = param(5, ge=1)


class CatchLoop:
    """A robot scene and a body-size model in closed loop.

    Parameters
    ----------
    scene : robot_bridge.CatchScene
        The body.
    model : cx_bodysize.BodySizeModel or None
        The brain (None for an agent that decides outside the loop: :meth:`observe` and
        :meth:`act` need none).
    params : LoopParams, optional
    learn : bool
        Apply Eq. 3 after each trial (False: a frozen model, no exploration).
    """

    def __init__(
        self,
        scene,
        model: BodySizeModel | None,
        params: LoopParams | None = None,
        *,
        learn: bool = True,
    ) -> None:
        self.scene = scene
        self.model = model
        self.params = LoopParams() if params is None else params
        self.learn = learn
        self.trial = 0
        self.ball = 0
        self.last_decision = None
        #: (scene time in s, Decision) of every decision, for exports (NWB, Neo).
        self.decisions: list = []
        self._ball_px = math.nan  # the ball's image size at the last look, standing

    def reset(self) -> None:
        """Reset the scene and the trial counters (the model keeps what it learned)."""
        self.scene.reset()
        self.trial = 0
        self.ball = 0
        self.last_decision = None
        self.decisions = []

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

    def _near(self) -> bool:
        return self._ball_px >= self.params.near_ball_px

    def _give_up_steps(self) -> int:
        return self.params.near_give_up_steps if self._near() else self.params.give_up_steps

    def observe(self) -> Observation:
        """The senses of one decision: approach while the ball looks too small, then stand
        and look, crouch and look.

        Raises
        ------
        RuntimeError
            If the ball cannot be seen any more (it was lost), so no trial is possible.
        """
        t0 = self.scene.time_s
        if not self._prefilter():
            raise RuntimeError(f"ball {self.ball} is out of view; the trial cannot be run")
        alpha, beta, E = self.scene.acquire_parallax()
        return Observation(
            alpha,
            beta,
            E,
            self._ball_px,
            network_angles(alpha, beta),
            self._near(),
            self.scene.ball_distance_m,
            t0,
        )

    def act(self, action: Action, observation: Observation | None = None) -> bool | None:
        """Run the motor program of ``action``; the camera's judgement of a reach (None for an
        approach). A catch counts the ball."""
        if action is Action.APPROACH:
            self.scene.approach(self._give_up_steps())
            return None
        success = self.scene.attempt_catch()
        if success:
            self.ball += 1
        elif action is Action.REACH:
            if self.params.after_failure_steps:
                self.scene.approach(self.params.after_failure_steps)
        else:  # a failed exploratory attempt: the give-up was right, approach
            self.scene.approach(self._give_up_steps())
        return success

    def _row_start(self, obs) -> dict:
        """The columns every trial row starts with, from the trial's observation."""
        return {
            "trial": self.trial,
            "ball": self.ball,
            "distance_m": obs.distance_m,  # ground truth, for the record only
            "alpha": obs.alpha,
            "beta": obs.beta,
            "E_m": obs.E_m,
            "t_start_s": obs.t_start_s,
        }

    def step(self) -> dict:
        """Run one trial; return its row (see ``TRIAL_COLUMNS``).

        Raises
        ------
        RuntimeError
            If the ball cannot be seen any more (it was lost), so no trial is possible.
        """
        obs = self.observe()
        row = self._row_start(obs)
        if obs.angles is None:
            # No usable parallax (e.g. noise made beta <= alpha): treat as too far.
            row.update(
                k=math.nan,
                k_eq1=math.nan,
                fired=False,
                explore=False,
                attempted=False,
                success=None,
                outcome=Outcome.NO_PARALLAX.value,
            )
            self.act(Action.APPROACH, obs)
        else:
            # Exploration tests the reach boundary: only where the ball looks near.
            explore = None if self.learn and obs.near else False
            decision = self.model.decide(*obs.angles, explore=explore)
            self.last_decision = decision
            self.decisions.append((self.scene.time_s, decision))
            action = (
                Action.REACH
                if decision.fired
                else Action.EXPLORE
                if decision.explore
                else Action.APPROACH
            )
            success = self.act(action, obs)
            # A frozen model learns nothing, but its trial is labelled the same way.
            outcome = (
                self.model.learn(decision, success)
                if self.learn
                else classify(decision.fired, decision.reach, success)
            )
            row.update(
                k=decision.k,
                k_eq1=decision.estimate.k_eq1,
                fired=decision.fired,
                explore=decision.explore,
                attempted=decision.reach,
                success=success,
                outcome=outcome.value,
            )
        row["t_stop_s"] = self.scene.time_s
        row["v_th"] = self.model.v_th
        row["robot_x_m"] = float(self.scene.robot.toe_x())
        row["ball_x_m"] = float(self.scene.world.ball.position.x)
        self.trial += 1
        return row


#: Columns of a trial row of the n-step plan (plan.csv), beside those of ``TRIAL_COLUMNS``:
#: the neuron acted on (``neuron``, empty for an approach), the steps walked before the
#: reach (``plan_steps``) and the distance they covered (``walked_m``, m, measured), and
#: every neuron's decision and V_th after the trial (``fired_<name>``, ``v_th_<name>``, mV).
PLAN_BASE_COLUMNS = (
    "trial",
    "ball",
    "distance_m",
    "alpha",
    "beta",
    "E_m",
    "k",
    "neuron",
    "plan_steps",
    "walked_m",
    "explore",
    "attempted",
    "success",
    "outcome",
    "robot_x_m",
    "t_start_s",
    "t_stop_s",
)


def plan_columns(names) -> tuple[str, ...]:
    """The columns of a plan trial row for output neurons ``names``."""
    return (
        *PLAN_BASE_COLUMNS,
        *(f"fired_{n}" for n in names),
        *(f"v_th_{n}" for n in names),
    )


class PlanLoop(CatchLoop):
    """Reach within n steps: several output neurons, one per number of steps.

    Output neuron ``names[n]`` stands for "reachable after ``steps[n]`` steps". After one
    parallax decision the robot takes the smallest n whose neuron fires: it walks that
    many steps without looking again and reaches. Each neuron learns by Eq. 3 from the
    outcome of the reaches it led to: a miss raises its V_th (an incorrect attempt). An
    incorrect give-up is found as in the one-neuron loop, by exploring: when neuron n fires
    but neuron n-1 (fewer steps) is silent, the robot sometimes reaches after the steps of
    n-1 instead; a catch then lowers n-1's V_th, a miss leaves it (a correct give-up).
    When no neuron fires and the ball looks near, it sometimes explores with the last one.
    With no neuron firing it approaches, as the one-neuron loop does after a give-up.

    Parameters
    ----------
    scene : robot_bridge.CatchScene
    model : cx_bodysize.MultiOutputModel
        Its neurons, in order of their steps.
    steps : sequence of int
        The steps of each neuron (``steps[n]`` for ``model.names[n]``), increasing, >= 0.
    params : LoopParams, optional
    learn : bool
        Apply Eq. 3 and explore (False: a frozen model).
    """

    def __init__(
        self, scene, model, steps, params: LoopParams | None = None, *, learn: bool = True
    ):
        super().__init__(scene, model, params, learn=learn)
        steps = tuple(steps)
        if len(steps) != len(model.names):
            raise ValueError(
                f"steps must give one step count per output neuron ({len(model.names)}), got {steps!r}"
            )
        for s in steps:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"steps must be integers >= 0, got {steps!r}")
        if list(steps) != sorted(set(steps)):
            raise ValueError(f"steps must increase from neuron to neuron, got {steps!r}")
        self.steps = dict(zip(model.names, steps, strict=True))
        self.columns = plan_columns(model.names)
        #: Steps walked on a plan and the distance they covered (m), for the step length.
        self.plan_steps_walked = 0
        self.plan_walked_m = 0.0

    def _walk(self, steps: int) -> float:
        if steps == 0:
            return 0.0
        walked = self.scene.approach(steps)
        self.plan_steps_walked += steps
        self.plan_walked_m += walked
        return walked

    def step(self) -> dict:
        """Run one trial of the plan; return its row (see :func:`plan_columns`)."""
        obs = self.observe()
        names = self.model.names
        row = {
            **self._row_start(obs),
            "neuron": "",
            "plan_steps": 0,
            "walked_m": 0.0,
            "explore": False,
            "attempted": False,
            "success": None,
        }
        fired = dict.fromkeys(names, False)
        if obs.angles is None:
            row.update(k=math.nan, outcome=Outcome.NO_PARALLAX.value)
            self.scene.approach(self._give_up_steps())
        else:
            d = self.model.decide(*obs.angles)
            self.decisions.append((self.scene.time_s, d))
            self.last_decision = d
            fired = d.fired
            chosen = d.first_fired()
            at = names.index(chosen) if chosen is not None else len(names)
            explore = None
            if self.learn and at > 0 and (chosen is not None or obs.near):
                candidate = names[at - 1]
                if self.model.draw_explore(candidate):
                    explore = candidate
            neuron = explore or chosen
            if neuron is None:  # every neuron silent: approach, nothing learned
                row.update(k=d.k, outcome=Outcome.UNTESTED_GIVE_UP.value)
                self.scene.approach(self._give_up_steps())
            else:
                n = self.steps[neuron]
                walked = self._walk(n)
                success = self.scene.attempt_catch()
                if success:
                    self.ball += 1
                elif explore is not None and n == 0:
                    # A failed exploration where it stood: the give-up was right, walk on.
                    self.scene.approach(self._give_up_steps())
                outcome = (
                    self.model.learn(neuron, d, attempted=True, success=success)
                    if self.learn
                    else classify(d.fired[neuron], True, success)
                )
                row.update(
                    k=d.k,
                    neuron=neuron,
                    plan_steps=n,
                    walked_m=walked,
                    explore=explore is not None,
                    attempted=True,
                    success=success,
                    outcome=outcome.value,
                )
        row["t_stop_s"] = self.scene.time_s
        row["robot_x_m"] = float(self.scene.robot.toe_x())
        for name in names:
            row[f"fired_{name}"] = bool(fired[name])
            row[f"v_th_{name}"] = self.model.v_th[name]
        self.trial += 1
        return row
