"""The fly's body-size circuit: the PB parallax network and a decision neuron, batched.

The same circuit as :class:`cx_bodysize.BodySizeModel` (``DEFAULT_PB_PARAMS``: N = 90,
75 ms decision window at dt = 0.2 ms; the decision neuron with I_A = -g_A V_th), but evaluated for many
(fly, gap) decisions at once, each with its own V_th, in one Brian2 run per batch.
"""

from __future__ import annotations

import numpy as np

from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.output import DecisionNeuron, DecisionParams
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

__all__ = ["FlyBrain"]


class FlyBrain:
    """Decide "attempt or not" for many parallax measurements in one network run.

    Parameters
    ----------
    pb_params : ParallaxParams, optional
        Default ``cx_bodysize.model.DEFAULT_PB_PARAMS`` (the paper's network, 75 ms window).
    decision_params : DecisionParams, optional
        The decision neuron (default: g_A = 1 /ms, g_D = 4 mV/ms).
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    """

    def __init__(
        self,
        pb_params: ParallaxParams | None = None,
        decision_params: DecisionParams | None = None,
        *,
        engine: str | None = None,
    ) -> None:
        self.network = ParallaxNetwork(
            DEFAULT_PB_PARAMS if pb_params is None else pb_params,
            engine=engine,
            readout=DecisionNeuron(decision_params),
        )

    @property
    def engine(self) -> str:
        """The Brian2 engine the network runs on."""
        return self.network.engine

    def decide(self, alphas, betas, v_th) -> tuple[np.ndarray, np.ndarray]:
        """Run the circuit once per angle pair.

        Parameters
        ----------
        alphas, betas : array_like of float, rad, shape (n,)
            Bearings of the far edge at P1 and P2 (beta > alpha).
        v_th : float or array_like of float, mV, shape (n,)
            Each decision neuron's threshold.

        Returns
        -------
        fired : ndarray of bool, shape (n,)
            Whether the decision neuron fired ("the gap is crossable: attempt").
        k : ndarray of float, shape (n,)
            The PB estimate of D/E (NaN out of the network's range).
        """
        batch = self.network.run_batch(alphas, betas, v_th=v_th)
        return np.asarray(batch.readout["fired"], dtype=bool), batch.k

    def decide_dark(self, v_th) -> np.ndarray:
        """Whether the decision neuron fires with no visual input, for each V_th.

        ``v_th`` is an array_like of float in mV, shape (n,). In the dark the PB gives no
        winner and so no drive: only the decision neuron's bias and I_A = -g_A V_th act.
        Returns ndarray of bool, shape (n,).
        """
        v = np.atleast_1d(np.asarray(v_th, dtype=float))
        batch = self.network.run_dark(int(v.size), v_th=v)
        return np.asarray(batch.readout["fired"], dtype=bool)
