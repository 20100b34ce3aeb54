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

from cx_bodysize.model import BodySizeModel
from cx_bodysize.plasticity import Outcome, classify
from cx_bodysize.validation import Validated, param

__all__ = ["LoopParams", "CatchLoop", "TRIAL_COLUMNS", "network_angles"]

#: Columns of a trial row (trials.csv).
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
)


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
        Steps after a silent decision. Six steps are 15 cm, +-1.8 cm at three standard
        deviations of the 10% step noise: the largest count that cannot carry the robot
        across the band of reachable distances without the tool (from the ball touching
        the toes, 3.5 cm, to the reach, 21 cm) without a decision in between.
    after_failure_steps : int
        Steps after a failed attempt ("firing and not taken"). 0, the default, makes the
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
    after_failure_steps: int = param(0, ge=0)
    max_blind_moves: int = param(5, ge=1)


class CatchLoop:
    """A robot scene and a body-size model in closed loop.

    Parameters
    ----------
    scene : robot_bridge.CatchScene
        The body.
    model : cx_bodysize.BodySizeModel
        The brain.
    params : LoopParams, optional
    learn : bool
        Apply Eq. 3 after each trial (False: a frozen model, no exploration).
    """

    def __init__(
        self, scene, model: BodySizeModel, params: LoopParams | None = None, *, learn: bool = True
    ) -> None:
        self.scene = scene
        self.model = model
        self.params = LoopParams() if params is None else params
        self.learn = learn
        self.trial = 0
        self.ball = 0
        self.last_decision = None

    def reset(self) -> None:
        """Reset the scene and the trial counters (the model keeps what it learned)."""
        self.scene.reset()
        self.trial = 0
        self.ball = 0
        self.last_decision = None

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
                return True
            self.scene.approach(self.params.far_approach_steps)

    def step(self) -> dict:
        """Run one trial; return its row (see ``TRIAL_COLUMNS``).

        Raises
        ------
        RuntimeError
            If the ball cannot be seen any more (it was lost), so no trial is possible.
        """
        if not self._prefilter():
            raise RuntimeError(f"ball {self.ball} is out of view; the trial cannot be run")
        alpha, beta, E = self.scene.acquire_parallax()
        row = {
            "trial": self.trial,
            "ball": self.ball,
            "distance_m": self.scene.ball_distance_m,  # ground truth, for the record only
            "alpha": alpha,
            "beta": beta,
            "E_m": E,
        }
        angles = network_angles(alpha, beta)
        if angles is None:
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
            self.scene.approach(self.params.give_up_steps)
        else:
            decision = self.model.decide(*angles, explore=None if self.learn else False)
            self.last_decision = decision
            success = self.scene.attempt_catch() if decision.reach else None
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
            if success:
                self.ball += 1
            elif decision.reach:
                if self.params.after_failure_steps:
                    self.scene.approach(self.params.after_failure_steps)
            else:
                self.scene.approach(self.params.give_up_steps)
        row["v_th"] = self.model.v_th
        row["robot_x_m"] = float(self.scene.robot.toe_x())
        row["ball_x_m"] = float(self.scene.world.ball.position.x)
        self.trial += 1
        return row
