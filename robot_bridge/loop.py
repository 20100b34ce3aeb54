"""The closed loop of a catch trial: sense -> brain -> act -> outcome -> learn.

One trial is one parallax decision and the action it leads to (the paper's 40 and 50
trials count these)::

    look (stand)   ball image smaller than ``min_ball_px``?  -> approach five steps, no trial
    acquire        stand/look (alpha), crouch/look (beta), E from proprioception
    decide         the agent: the PB and the output neuron(s); fire = "reachable"
    act            fired (or exploring): attempt_catch(), judged by the camera
                   silent: approach ``give_up_steps`` steps, then a new acquisition
                   failed attempt: try again from where it stands (``after_failure_steps``)
    learn          Eq. 3 on the outcome the camera saw

The senses and the motor programs are :class:`~robot_bridge.tasks.catch.ReachTrial`'s, the
policy :class:`~robot_bridge.agent.BodySizeAgent`'s, and the experiments run both in
:class:`~robot_bridge.tasks.catch.CatchEnv`. :class:`CatchLoop` and :class:`PlanLoop` are
the two on a scene that a protocol of its own owns (the top-view arena places the ball
itself), one trial per :meth:`~CatchLoop.step`; :func:`catch_row` and :func:`plan_row` make
every table row, whichever runs the trial.
"""

from __future__ import annotations

from robot_bridge.agent import BodySizeAgent
from robot_bridge.tasks.base import network_angles
from robot_bridge.tasks.catch import LoopParams, ReachTrial

__all__ = [
    "LoopParams",
    "CatchLoop",
    "PlanLoop",
    "TRIAL_COLUMNS",
    "PLAN_BASE_COLUMNS",
    "PARALLAX_COLUMNS",
    "OUTCOME_COLUMNS",
    "TIME_COLUMNS",
    "catch_row",
    "network_angles",
    "plan_columns",
    "plan_row",
]

#: The columns of a decision's parallax in every robot table: the angles alpha and beta
#: (rad), the camera's baseline E (m) and the PB's k.
PARALLAX_COLUMNS = ("alpha", "beta", "E_m", "k")
#: The columns of a decision's outcome in every robot table: whether it explored, whether an
#: attempt was made and succeeded, and Eq. 3's Outcome value.
OUTCOME_COLUMNS = ("explore", "attempted", "success", "outcome")
#: The scene times (s) at the start and at the end of a trial.
TIME_COLUMNS = ("t_start_s", "t_stop_s")

#: Columns of a trial row (trials.csv): the trial and ball (0-based), the true toe-to-ball
#: distance (m, for the record only), the angles alpha and beta (rad) and the baseline E
#: (m) the camera measured, the PB's k and Eq. 1's, whether the decision neuron fired,
#: whether it explored, whether an attempt was made and took the ball, the Outcome value,
#: V_th after the trial (mV), the toes' and the ball's positions (m), the tool (m), and the
#: scene times (s) at the start and at the end of the trial.
TRIAL_COLUMNS = (
    *("trial", "ball", "distance_m", *PARALLAX_COLUMNS, "k_eq1", "fired", *OUTCOME_COLUMNS),
    *("v_th", "robot_x_m", "ball_x_m", "tool_length_m", *TIME_COLUMNS),
)


def _start(before: dict) -> dict:
    """The columns every trial row starts with, from the info of its observation."""
    return {
        "trial": before["trial"],
        "ball": before["ball"],
        "distance_m": before["distance_m"],  # ground truth, for the record only
        "alpha": before["alpha_signed"],
        "beta": before["beta_signed"],
        "E_m": before["E_m"],
        "t_start_s": before["t_start_s"],
    }


def catch_row(before: dict, record: dict, after: dict) -> dict:
    """A row of ``trials.csv`` (``TRIAL_COLUMNS``) from the observation's info, the agent's
    record (:attr:`BodySizeAgent.record`) and the step's info."""
    (fired,) = record["fired"].values() or (False,)
    (v_th,) = record["v_th"].values()
    return {
        **_start(before),
        "k": record["k"],
        "k_eq1": record["k_eq1"],
        "fired": bool(fired),
        "explore": record["explore"],
        "attempted": record["attempted"],
        "success": record["success"],
        "outcome": record["outcome"],
        "t_stop_s": after["t_stop_s"],
        "v_th": v_th,
        "robot_x_m": after["robot_x_m"],
        "ball_x_m": after["ball_x_m"],
        "tool_length_m": after["tool_length_m"],
    }


class CatchLoop:
    """A robot scene and a body-size model in closed loop, one trial per :meth:`step`.

    Parameters
    ----------
    scene : robot_bridge.CatchScene
        The body.
    model : cx_bodysize.BodySizeModel or cx_bodysize.MultiOutputModel
        The brain.
    params : LoopParams, optional
    learn : bool
        Apply Eq. 3 after each trial (False: a frozen model, no exploration).
    """

    #: The steps before the reach of each option (one: reach where it stands).
    steps: tuple[int, ...] = (0,)

    def __init__(self, scene, model, params: LoopParams | None = None, *, learn: bool = True):
        self.params = LoopParams() if params is None else params
        self.learn = learn
        self.agent = BodySizeAgent(model, learn=learn, near_px=self.params.near_ball_px)
        self.model = model
        self._trial = ReachTrial(scene, self.params, self.steps)
        self.trial = 0
        #: (scene time in s, Decision) of every decision, for exports (NWB, Neo).
        self.decisions: list = []

    @property
    def scene(self):
        """The scene the trials run on."""
        return self._trial.scene

    @scene.setter
    def scene(self, scene) -> None:
        self._trial.scene = scene

    @property
    def ball(self) -> int:
        """The balls caught."""
        return self._trial.ball

    @property
    def last_decision(self):
        """The last trial's decision (None without parallax)."""
        return self.agent.last_decision

    def reset(self) -> None:
        """Reset the scene and the trial counters (the model keeps what it learned)."""
        self.scene.reset()
        self._trial.ball = 0
        self.trial = 0
        self.agent.reset()
        self.decisions = []

    def _run(self) -> tuple[dict, dict]:
        observation, before = self._trial.observe()
        before["trial"] = self.trial
        action = self.agent.act(observation)
        if self.agent.last_decision is not None:
            self.decisions.append((before["t_decide_s"], self.agent.last_decision))
        after = self._trial.execute(action)
        self.agent.learn(after["success"])
        self.trial += 1
        return before, after

    def step(self) -> dict:
        """Run one trial; return its row (see ``TRIAL_COLUMNS``).

        Raises
        ------
        RuntimeError
            If the ball cannot be seen any more (it was lost), so no trial is possible.
        """
        before, after = self._run()
        return catch_row(before, self.agent.record, after)


#: Columns of a trial row of the n-step plan (plan.csv), beside those of ``TRIAL_COLUMNS``:
#: the neuron acted on (``neuron``, empty for an approach), the steps walked before the
#: reach (``plan_steps``) and the distance they covered (``walked_m``, m, measured), and
#: every neuron's decision and V_th after the trial (``fired_<name>``, ``v_th_<name>``, mV).
PLAN_BASE_COLUMNS = (
    *("trial", "ball", "distance_m", *PARALLAX_COLUMNS, "neuron", "plan_steps", "walked_m"),
    *(*OUTCOME_COLUMNS, "robot_x_m", *TIME_COLUMNS),
)


def plan_columns(names) -> tuple[str, ...]:
    """The columns of a plan trial row for output neurons ``names``."""
    return (
        *PLAN_BASE_COLUMNS,
        *(f"fired_{n}" for n in names),
        *(f"v_th_{n}" for n in names),
    )


def plan_row(before: dict, record: dict, after: dict, names) -> dict:
    """A row of ``plan.csv`` (:func:`plan_columns`) from the observation's info, the
    agent's record and the step's info."""
    fired = record["fired"]
    return {
        **_start(before),
        "neuron": record["neuron"] or "",
        "plan_steps": after["plan_steps"],
        "walked_m": after["walked_m"],
        "explore": record["explore"],
        "attempted": record["attempted"],
        "success": record["success"],
        "k": record["k"],
        "outcome": record["outcome"],
        "t_stop_s": after["t_stop_s"],
        "robot_x_m": after["robot_x_m"],
        **{f"fired_{n}": bool(fired.get(n, False)) for n in names},
        **{f"v_th_{n}": record["v_th"][n] for n in names},
    }


class PlanLoop(CatchLoop):
    """Reach within n steps: several output neurons, one per number of steps.

    Output neuron ``names[n]`` stands for "reachable after ``steps[n]`` steps". After one
    parallax decision the robot takes the smallest n whose neuron fires: it walks that
    many steps without looking again and reaches. Each neuron learns by Eq. 3 from the
    outcome of the reaches it led to (the policy of :class:`~robot_bridge.agent.
    BodySizeAgent`: an incorrect give-up is found by exploring the neuron before the one
    that fired, or the last one when none fired and the ball looks near).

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
        steps = check_steps(steps, model.names)
        self.steps = steps
        super().__init__(scene, model, params, learn=learn)
        self.columns = plan_columns(model.names)

    def step(self) -> dict:
        """Run one trial of the plan; return its row (see :func:`plan_columns`)."""
        before, after = self._run()
        return plan_row(before, self.agent.record, after, self.model.names)


def check_steps(steps, names) -> tuple[int, ...]:
    """The steps of a plan's neurons: one per neuron, integers >= 0, increasing."""
    steps = tuple(steps)
    if len(steps) != len(names):
        raise ValueError(
            f"steps must give one step count per output neuron ({len(names)}), got {steps!r}"
        )
    for s in steps:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ValueError(f"steps must be integers >= 0, got {steps!r}")
    if list(steps) != sorted(set(steps)):
        raise ValueError(f"steps must increase from neuron to neuron, got {steps!r}")
    return steps
