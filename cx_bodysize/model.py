"""BodySizeModel: the PB parallax network, the decision neuron and Eq. 3, as one object.

This is the body-size model of the paper's Fig. 3: parallax angles in, a reach/no-reach
decision out, and a threshold V_th learned from the outcome of the robot's own actions.
It knows nothing of robots: ``robot_bridge.loop`` feeds it angles and outcomes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cx_bodysize.geometry import validate_angles
from cx_bodysize.io import read_json, write_json
from cx_bodysize.output import DecisionNeuron, DecisionParams
from cx_bodysize.pb import ParallaxEstimate, ParallaxNetwork, ParallaxParams
from cx_bodysize.plasticity import Outcome, PlasticityParams, classify, update_threshold
from cx_bodysize.validation import from_dict, to_dict

__all__ = ["Decision", "BodySizeModel", "DEFAULT_PB_PARAMS"]

#: The decision network. The decision neuron fires up to ~30 ms after the layer-2 winner
#: (itself by ~40 ms): on the accuracy grid at 25 thresholds no decision neuron fired after
#: 63 ms in a 200 ms window, so a decision runs for 75 ms. dt = 0.2 ms gave the same
#: decisions as 0.05 ms in 99.9% of those cases (``benchmarks/window_dt.py``).
DEFAULT_PB_PARAMS = ParallaxParams(window_ms=75.0, dt_ms=0.2)
_KIND = "body_size_model"


@dataclass(frozen=True)
class Decision:
    """One reach/no-reach decision.

    Attributes
    ----------
    alpha, beta : float, rad
        The parallax angles.
    k : float
        Decoded D/E (NaN when out of the network's range).
    winner : int or None
        The PB layer-2 winner.
    fired : bool
        Whether the decision neuron fired ("reachable").
    explore : bool
        Whether a silent decision is followed by an exploratory attempt.
    v_th : float, mV
        The threshold the decision was made with.
    output_spikes : ndarray, ms
        The decision neuron's spike times.
    estimate : ParallaxEstimate
        The PB run behind it (both layers' spikes, for rasters).
    """

    alpha: float
    beta: float
    k: float
    winner: int | None
    fired: bool
    explore: bool
    v_th: float
    output_spikes: np.ndarray = field(repr=False)
    estimate: ParallaxEstimate = field(repr=False)

    @property
    def reach(self) -> bool:
        """Whether the robot should attempt the catch (fired, or exploring)."""
        return self.fired or self.explore


def _check_state(v_th, trials, context: str) -> None:
    if (
        isinstance(v_th, bool)
        or not isinstance(v_th, int | float | np.floating)
        or not math.isfinite(v_th)
    ):
        raise ValueError(f"{context}: v_th must be a finite number (mV), got v_th={v_th!r}")
    if isinstance(trials, bool) or not isinstance(trials, int | np.integer) or trials < 0:
        raise ValueError(f"{context}: trials must be an integer >= 0, got trials={trials!r}")


class BodySizeModel:
    """The learned body model: distance by parallax, and a threshold learned by Eq. 3.

    Parameters
    ----------
    pb_params : ParallaxParams, optional
        The PB network (default: the paper's, with a 75 ms decision window at dt = 0.2 ms).
    decision_params : DecisionParams, optional
        The decision neuron (g_A = 1 as in the paper).
    plasticity : PlasticityParams, optional
        dV_th, the initial V_th (0, as in the paper) and the exploration probability.
    seed : int or numpy.random.Generator, optional
        Draws the exploratory attempts.
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    network : ParallaxNetwork, optional
        An already built network to share (e.g. another model's ``network``), so that many
        models with their own V_th cost one build. Its parameters must be this model's.
    stop_early : bool
        End each :meth:`decide` run once the decision neuron has fired (the decision is
        final then); silent decisions run the whole window. Turn off to record full spike
        trains, e.g. for rasters. ``docs/performance.md`` has the measured effect.

    Examples
    --------
    >>> model = BodySizeModel(seed=0)
    >>> d = model.decide(0.9, 1.3)            # doctest: +SKIP
    >>> outcome = model.learn(d, success=False)   # fired but not taken: V_th rises
    """

    def __init__(
        self,
        pb_params: ParallaxParams | None = None,
        decision_params: DecisionParams | None = None,
        plasticity: PlasticityParams | None = None,
        *,
        seed: int | np.random.Generator | None = None,
        engine: str | None = None,
        network: ParallaxNetwork | None = None,
        stop_early: bool = True,
    ) -> None:
        if not isinstance(stop_early, bool):
            raise ValueError(f"stop_early must be True or False, got stop_early={stop_early!r}")
        self.stop_early = stop_early
        self.pb_params = DEFAULT_PB_PARAMS if pb_params is None else pb_params
        self.decision_params = DecisionParams() if decision_params is None else decision_params
        self.plasticity = PlasticityParams() if plasticity is None else plasticity
        for name, value, cls in (
            ("pb_params", self.pb_params, ParallaxParams),
            ("decision_params", self.decision_params, DecisionParams),
            ("plasticity", self.plasticity, PlasticityParams),
        ):
            if not isinstance(value, cls):
                raise ValueError(f"{name} must be {cls.__name__}, got {value!r}")
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._engine = engine
        self._net: ParallaxNetwork | None = None
        if network is not None:
            readout = getattr(network, "readout", None)
            if (
                not isinstance(network, ParallaxNetwork)
                or network.params != self.pb_params
                or not isinstance(readout, DecisionNeuron)
                or readout.params != self.decision_params
            ):
                raise ValueError(
                    "network must be a ParallaxNetwork with this model's pb_params and a "
                    f"DecisionNeuron readout with its decision_params, got {network!r}"
                )
            self._net = network
        self.v_th = float(self.plasticity.v_th_init)
        self.trials = 0

    def __repr__(self) -> str:
        return f"BodySizeModel(v_th={self.v_th:.3f} mV, trials={self.trials})"

    @property
    def network(self) -> ParallaxNetwork:
        """The PB network with the decision neuron as its readout (built on first use)."""
        if self._net is None:
            self._net = ParallaxNetwork(
                self.pb_params,
                engine=self._engine,
                readout=DecisionNeuron(self.decision_params),
            )
        return self._net

    def decide(
        self,
        alpha: float,
        beta: float,
        *,
        explore: bool | None = None,
        stop_early: bool | None = None,
    ) -> Decision:
        """Decide whether a target seen at (alpha, beta) is reachable.

        Parameters
        ----------
        alpha, beta : float, rad
            Parallax angles at t1 and t2 (see :func:`cx_bodysize.parallax_ratio`).
        explore : bool, optional
            Force (True) or forbid (False) an exploratory attempt after a silent decision;
            by default it is drawn with probability ``plasticity.explore_prob``.
        stop_early : bool, optional
            Override the model's ``stop_early`` for this decision (False: record the whole
            window, for a raster).
        """
        a, b = validate_angles(alpha, beta)
        stop = self.stop_early if stop_early is None else stop_early
        est = self.network.estimate(a, b, stop_early=stop, v_th=self.v_th)
        fired = bool(est.readout["fired"][0])
        if explore is None:
            explore = (not fired) and bool(self.rng.random() < self.plasticity.explore_prob)
        spikes = est.readout["spike_times_ms"][0]
        return Decision(
            alpha=a,
            beta=b,
            k=est.k,
            winner=est.winner,
            fired=fired,
            explore=bool(explore) and not fired,
            v_th=self.v_th,
            output_spikes=np.asarray(spikes if spikes is not None else [], dtype=float),
            estimate=est,
        )

    def learn(self, decision: Decision, success: bool | None) -> Outcome:
        """Apply Eq. 3 to the outcome of a decision.

        Parameters
        ----------
        decision : Decision
            From :meth:`decide`, with this model's current V_th.
        success : bool or None
            Whether the attempt took the ball, as the robot saw it; None if no attempt was
            made (a silent, non-exploring decision).

        Returns
        -------
        Outcome
        """
        if not isinstance(decision, Decision):
            raise ValueError(f"decision must be a Decision, got {decision!r}")
        if success is not None and not isinstance(success, bool | np.bool_):
            raise ValueError(f"success must be True, False or None, got success={success!r}")
        if decision.reach and success is None:
            raise ValueError("this decision called for an attempt: give success=True or False")
        if not decision.reach and success is not None:
            raise ValueError(f"no attempt was called for, but success={success!r} was given")
        outcome = classify(decision.fired, decision.reach, success)
        self.v_th = update_threshold(self.v_th, outcome, self.plasticity)
        self.trials += 1
        return outcome

    def fires_batch(self, alphas, betas, v_th: float | None = None) -> np.ndarray:
        """Whether the decision neuron fires for many angle pairs (no exploration, no learning).

        Parameters
        ----------
        alphas, betas : array_like of float, rad, shape (n,)
            Parallax angle pairs.
        v_th : float, mV, optional
            The threshold to use (default: the model's V_th).

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        v = self.v_th if v_th is None else float(v_th)
        return np.asarray(
            self.network.run_batch(alphas, betas, v_th=v).readout["fired"], dtype=bool
        )

    def boundary_k(self, v_th: float | None = None, alpha: float = math.radians(45.0)) -> float:
        """The decision boundary in k = D/E: midway between the last firing and first silent k.

        ``v_th`` (mV) defaults to the model's; ``alpha`` (rad) is the angle the grid of k is
        realised with.

        Evaluated on the network's own grid (one k between each pair of gains), with one
        batched run. NaN if it fires nowhere; the network's k_max if it fires everywhere.
        """
        p = self.pb_params
        ks = p.gains[:-1] + p.gain_step / 2
        ks = ks[np.sin(alpha) / ks < 1]
        betas = alpha + np.arcsin(np.sin(alpha) / ks)
        fired = self.fires_batch(np.full(ks.size, alpha), betas, v_th)
        if not fired.any():
            return math.nan
        if fired.all():
            return float(p.k_max)
        last = int(np.flatnonzero(fired).max())
        return float(ks[last] + p.gain_step / 2)

    def copy(self) -> BodySizeModel:
        """An independent copy (V_th, trials, RNG state); the built network is shared."""
        new = BodySizeModel(
            self.pb_params,
            self.decision_params,
            self.plasticity,
            engine=self._engine,
            network=self._net,
            stop_early=self.stop_early,
        )
        new.v_th, new.trials = self.v_th, self.trials
        new.rng.bit_generator.state = self.rng.bit_generator.state
        return new

    # -- files ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Everything needed to continue learning: parameters, V_th, trials, RNG state."""
        return {
            "v_th": self.v_th,
            "trials": self.trials,
            "pb_params": to_dict(self.pb_params),
            "decision_params": to_dict(self.decision_params),
            "plasticity": to_dict(self.plasticity),
            "rng_state": self.rng.bit_generator.state,
        }

    def save(self, path: str | Path) -> Path:
        """Write the model as JSON (schema-tagged), atomically.

        Raises
        ------
        ValueError
            If V_th is not finite or the trial count is not a whole number >= 0 (such a
            file could not be loaded again); nothing is written then.
        """
        _check_state(self.v_th, self.trials, f"cannot save {self!r}")
        return write_json(path, self.to_dict(), kind=_KIND)

    @classmethod
    def load(cls, path: str | Path, *, engine: str | None = None) -> BodySizeModel:
        """Read a model written by :meth:`save`.

        Raises
        ------
        ValueError
            For a missing, corrupt or foreign file, or invalid contents, naming what is wrong.
        """
        data = read_json(path, kind=_KIND)
        where = str(path)
        try:
            model = cls(
                from_dict(ParallaxParams, data["pb_params"], source=where, prefix="pb_params."),
                from_dict(
                    DecisionParams, data["decision_params"], source=where, prefix="decision_params."
                ),
                from_dict(PlasticityParams, data["plasticity"], source=where, prefix="plasticity."),
                engine=engine,
            )
            v_th = data["v_th"]
            trials = data["trials"]
        except KeyError as exc:
            raise ValueError(f"{where!r} lacks the field {exc.args[0]!r}") from None
        _check_state(v_th, trials, f"{where!r} has an invalid state")
        model.v_th = float(v_th)
        model.trials = trials
        state = data.get("rng_state")
        if state is not None:
            try:
                model.rng.bit_generator.state = state
            except (TypeError, ValueError, KeyError) as exc:
                raise ValueError(f"{str(path)!r} has an invalid rng_state: {exc}") from None
        return model
