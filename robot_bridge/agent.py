"""The brain as an agent: ``reset()``, ``act(observation) -> action``, ``learn(success)``.

Every robot task (:mod:`robot_bridge.tasks`) offers M motor *options* (reach after 0
steps, reach after n steps, stride across a gap, ...), one per output neuron of the model,
in order of cost. Its action space is ``Discrete(1 + 2 M)``:

- ``0``: none of them (approach, give up, turn back);
- ``1 + 2 i``: option i because its neuron fired;
- ``2 + 2 i``: option i to explore (its neuron was silent).

The trial policy is written here once, for one output neuron (:class:`~cx_bodysize.
BodySizeModel`) and for several (:class:`~cx_bodysize.MultiOutputModel`):

1. no usable parallax: action 0, nothing learned (``Outcome.NO_PARALLAX``);
2. the PB and the output neurons decide; the option taken is the first whose neuron fires;
3. an incorrect give-up is found by exploring: the option before the chosen one (the last
   one when none fired) is sometimes tried instead, with that neuron's ``explore_prob``,
   when learning and when the target looks near (``near_px``; a fired neuron is always
   near enough);
4. Eq. 3 on what the body saw, for the neuron acted on (a one-neuron model also learns
   from a give-up: its correct or untested give-up, V_th unchanged).

The draws of exploration come from the model's own generator, in the order the loops of
0.2.0 drew them, so runs are the same bit for bit.
"""

from __future__ import annotations

import math

from cx_bodysize.model import BodySizeModel, OutputModel
from cx_bodysize.plasticity import Outcome, classify

__all__ = ["NO_OPTION", "BodySizeAgent", "action_of", "option_of"]

#: The action that takes none of the options.
NO_OPTION = 0


def action_of(option: int | None, explore: bool = False) -> int:
    """The action that takes ``option`` (None: none), fired or exploring."""
    return NO_OPTION if option is None else 1 + 2 * int(option) + int(bool(explore))


def option_of(action: int) -> tuple[int | None, bool]:
    """The option an action takes (None for none) and whether it explores."""
    a = int(action)
    return (None, False) if a == NO_OPTION else ((a - 1) // 2, (a - 1) % 2 == 1)


class BodySizeAgent:
    """A body-size model acting in a task environment (see the module's docstring).

    Parameters
    ----------
    model : BodySizeModel or MultiOutputModel
        The brain; its neurons stand for the task's options in order.
    learn : bool
        Apply Eq. 3 and explore (False: a frozen model, which never explores).
    near_px : float or None, px
        Explore a silent decision only when the target's image (the observation's fourth
        entry) is at least this large; None: always.

    Attributes
    ----------
    last_decision : Decision or MultiDecision or None
        The decision of the last :meth:`act` (None without usable parallax).
    """

    def __init__(self, model, *, learn: bool = True, near_px: float | None = None) -> None:
        if not isinstance(model, OutputModel):
            raise TypeError(
                f"BodySizeAgent.model must be a BodySizeModel or a MultiOutputModel, got {model!r}"
            )
        if not isinstance(learn, bool):
            raise TypeError(f"BodySizeAgent.learn must be True or False, got {learn!r}")
        self.model = model
        self.learn_on = learn
        self.near_px = near_px
        self.single = isinstance(model, BodySizeModel)
        self.names = tuple(model.names)
        self.reset()

    def reset(self) -> None:
        """Forget the pending trial and the last decision (the model keeps what it learned)."""
        self.last_decision = None
        self._record: dict = {}
        self._pending = None

    # -- one trial --------------------------------------------------------------------
    def _fired(self, d) -> dict:
        return {self.names[0]: d.fired} if self.single else dict(d.fired)

    def act(self, observation) -> int:
        """The action for an observation ``(alpha, beta, E_m, size_px, usable)`` (rad, rad,
        m, px, 0 or 1): see the module's docstring."""
        alpha, beta, _, size_px, usable = (float(x) for x in observation[:5])
        self._pending = None
        if not usable:
            self.last_decision = None
            self._record = {"k": math.nan, "k_eq1": math.nan, "fired": {}, "neuron": None}
            return NO_OPTION
        near = self.near_px is None or size_px >= self.near_px
        model = self.model
        if self.single:
            d = model.decide(alpha, beta, explore=None if self.learn_on and near else False)
            at = 0 if d.fired else 1
            explore = d.explore
        else:
            d = model.decide(alpha, beta)
            chosen = d.first_fired()
            at = self.names.index(chosen) if chosen is not None else len(self.names)
            explore = False
            if self.learn_on and at > 0 and (chosen is not None or near):
                explore = model.draw_explore(self.names[at - 1])
        self.last_decision = d
        option = at - 1 if explore else (at if at < len(self.names) else None)
        self._pending = (option, explore)
        self._record = {
            "k": d.k,
            "k_eq1": d.estimate.k_eq1,
            "fired": self._fired(d),
            "neuron": None if option is None else self.names[option],
        }
        return action_of(option, explore)

    def learn(self, success: bool | None) -> Outcome:
        """Eq. 3 on the outcome of the last action (``success``: did it take the target, as
        the body saw it; None without an attempt); returns the trial's Outcome."""
        d = self.last_decision
        option, explore = self._pending if self._pending is not None else (None, False)
        if d is None or self._pending is None:
            outcome = Outcome.NO_PARALLAX
        elif self.single:
            learn = self.model.learn if self.learn_on else None
            outcome = learn(d, success) if learn else classify(d.fired, d.reach, success)
        elif option is not None or len(self.names) == 1:
            # The neuron acted on; a one-neuron model also learns from its give-up.
            name = self.names[0 if option is None else option]
            attempted = option is not None
            if self.learn_on:
                outcome = self.model.learn(name, d, attempted=attempted, success=success)
            else:
                outcome = classify(d.fired[name], attempted, success)
        else:
            outcome = Outcome.UNTESTED_GIVE_UP  # every neuron silent: nothing learned
        self._pending = None
        self._record.update(
            explore=bool(explore),
            attempted=option is not None,
            success=success,
            outcome=outcome.value,
        )
        return outcome

    @property
    def record(self) -> dict:
        """The last trial's decision, for its table row: ``k``, ``k_eq1``, ``fired`` (by
        neuron), ``neuron`` (acted on, None for none), ``explore``, ``attempted``,
        ``success``, ``outcome`` and ``v_th`` (by neuron, after learning)."""
        v = self.model.v_th
        return {**self._record, "v_th": {self.names[0]: v} if self.single else dict(v)}

    def freeze(self) -> None:
        """Stop learning and exploring (the test phase of a protocol)."""
        self.learn_on = False
