"""CentralComplex: the PB, FB, EB and the decision neuron as one object (paper Fig. 1).

The paper's Fig. 1 places the body-size circuit inside the central complex: the visual
system sends *where* and *what* to the PB and the FB; the PB estimates distance by
parallax and the decision neuron gates the reach (``BodySizeModel``); the FB steers and
learns which objects pay; the EB keeps the target's bearing in memory. A robot loop talks
to this one object, in the order InvertPy's central complex reads (compass -> memory ->
steering)::

    cx.see(bearing)            EB: a cue at the target's bearing starts / refreshes the bump
    cx.turned(turn)            EB: self-rotation shifts the bump
    cx.steer()                 FB: remembered bearing vs heading -> turn command
    cx.choose(features)        FB: which visible object to go for
    cx.decide(alpha, beta)     PB + decision neuron: reach or not (Eq. 1-2)
    cx.learn(decision, ok)     Eq. 3 on V_th
    cx.reinforce(choice, r)    FB's three-factor rule
"""

from __future__ import annotations

import math

import numpy as np

from cx_bodysize.eb import EBRecord, EllipsoidBody
from cx_bodysize.fb import Choice, FanShapedBody, SteerCommand
from cx_bodysize.model import BodySizeModel, Decision
from cx_bodysize.plasticity import Outcome

__all__ = ["CentralComplex"]


class CentralComplex:
    """One coordinator for the four circuits.

    Parameters
    ----------
    pb : BodySizeModel
        The PB parallax network with its learned threshold (the body-size model). It
        carries the decision neuron; ``decision`` may name it again.
    fb : FanShapedBody
    eb : EllipsoidBody
    decision : BodySizeModel, optional
        The decision neuron's owner; must be ``pb`` itself (the PB network and the
        decision neuron run as one Brian2 network). Given for the paper's four-part
        picture; None means ``pb``.
    cue_ms : float, ms
        Length of the EB cue each time the target is seen.
    """

    def __init__(
        self,
        pb: BodySizeModel,
        fb: FanShapedBody,
        eb: EllipsoidBody,
        decision: BodySizeModel | None = None,
        *,
        cue_ms: float = 300.0,
    ) -> None:
        if not isinstance(pb, BodySizeModel):
            raise ValueError(f"pb must be a BodySizeModel, got {pb!r}")
        if not isinstance(fb, FanShapedBody):
            raise ValueError(f"fb must be a FanShapedBody, got {fb!r}")
        if not isinstance(eb, EllipsoidBody):
            raise ValueError(f"eb must be an EllipsoidBody, got {eb!r}")
        if decision is not None and decision is not pb:
            raise ValueError("decision must be the pb's BodySizeModel (they run as one network)")
        if not (isinstance(cue_ms, int | float) and math.isfinite(cue_ms) and cue_ms > 0):
            raise ValueError(f"cue_ms must be a positive number of ms, got cue_ms={cue_ms!r}")
        self.pb = pb
        self.decision = pb
        self.fb = fb
        self.eb = eb
        self.cue_ms = float(cue_ms)
        self._v_th_init = pb.plasticity.v_th_init

    def __repr__(self) -> str:
        return f"CentralComplex(pb={self.pb!r}, fb={self.fb!r}, eb={self.eb!r})"

    def reset(self) -> None:
        """Reset every part: the EB's bump, the FB's weights, the PB's V_th and trial count."""
        self.eb.reset()
        self.fb.reset()
        self.pb.v_th = float(self._v_th_init)
        self.pb.trials = 0

    # --- EB ------------------------------------------------------------------------------
    def see(self, bearing_rad: float) -> EBRecord:
        """The target is seen at ``bearing_rad`` (rad, left positive): cue the EB."""
        return self.eb.cue(bearing_rad, self.cue_ms)

    def turned(self, turn_rad: float) -> EBRecord:
        """The robot turned in place by ``turn_rad`` (rad, left positive): shift the bump."""
        return self.eb.rotate(turn_rad)

    def wait(self, duration_ms: float) -> EBRecord:
        """Time passes with the target out of view (memory), for ``duration_ms`` (ms)."""
        return self.eb.hold(duration_ms)

    @property
    def remembered_bearing(self) -> float:
        """The EB's decoded target bearing, rad (NaN without a bump)."""
        return self.eb.bearing

    # --- FB ------------------------------------------------------------------------------
    def steer(self, heading_rad: float = 0.0) -> SteerCommand | None:
        """FB steering from the remembered bearing; None if the EB holds no target.

        ``heading_rad`` (rad) is the current heading in the EB's frame.
        """
        b = self.remembered_bearing
        if not math.isfinite(b):
            return None
        return self.fb.steer(b, heading_rad)

    def choose(self, features) -> Choice:
        """FB visual choice among visible objects (see :meth:`FanShapedBody.choose`)."""
        return self.fb.choose(features)

    def reinforce(self, choice: Choice, reward: float) -> np.ndarray:
        """FB visual learning from the outcome of a choice."""
        return self.fb.reinforce(choice, reward)

    # --- PB and the decision neuron --------------------------------------------------------
    def decide(self, alpha: float, beta: float, *, explore: bool | None = None) -> Decision:
        """Reach or not, from parallax angles alpha, beta in rad (see :meth:`BodySizeModel.decide`)."""
        return self.pb.decide(alpha, beta, explore=explore)

    def learn(self, decision: Decision, success: bool | None) -> Outcome:
        """Eq. 3 on the decision neuron's threshold."""
        return self.pb.learn(decision, success)

    @property
    def v_th(self) -> float:
        """The decision neuron's learned threshold, mV."""
        return self.pb.v_th
