"""Fan-shaped body: orientation control and visual learning (paper Fig. 1).

The paper's Fig. 1 gives the fan-shaped body (FB) two jobs: it "participates to visual
learning and orientation control". Both are small Brian2 networks of Izhikevich class-1
neurons, built once into one network and reset with ``store()``/``restore()`` per call.

Orientation control (steering)
    Two steering neurons, left and right (the fly's FB-to-LAL output, lumped), compare
    the remembered target bearing theta_T (from the EB) with the current heading h::

        err     = wrap(theta_T - h)                       (rad, left positive)
        I_L     = I_0 + g_s min(max(err, 0), pi/2) / (pi/2)
        I_R     = I_0 + g_s min(max(-err, 0), pi/2) / (pi/2)

    The side that fires more gives the turn direction; the difference of their spike
    counts in the window, capped at ``max_turn_steps``, the number of turn steps. Below
    the class-1 threshold (the dead zone, a few degrees) neither fires: the target is ahead.

Visual learning
    For each visible object o a feature neuron per feature f (colour: red, blue) fires
    when o has that feature, and excites o's choice neuron through a plastic weight w_f
    shared by all objects. Choice neurons inhibit each other; the first to fire is the
    choice. A three-factor rule learns w from reward: each synapse keeps an eligibility
    (pre-post spike pairings, STDP-like traces) and after the outcome::

        w_f <- clip(w_f + eta (R - R_0) min(e_f / e_norm, 1), 0, w_max)

    with R = 1 for a reward, 0 for none, and R_0 = 0.5. All weights start equal
    (neutral), so before conditioning the per-trial noise decides the choice.

See ``docs/central_complex.md`` for the parameters and the measured choice rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import brian2 as b2
import numpy as np

from cx_bodysize import engine as _engine
from cx_bodysize.eb import wrap_angle
from cx_bodysize.engine.network import Built
from cx_bodysize.neurons import IzhikevichParams, class_1, make_izhikevich_group
from cx_bodysize.validation import Validated, param

__all__ = ["FBParams", "SteerCommand", "Choice", "FanShapedBody", "FEATURES", "build_fb"]

#: The visual features the FB can learn about (colours of the balls).
FEATURES = ("red", "blue")


@dataclass(frozen=True)
class FBParams(Validated):
    """Parameters of the FB's steering and visual-learning circuits.

    Attributes
    ----------
    steer_offset : float, mV/ms
        I_0, the steering neurons' input at zero error (below the class-1 threshold of
        about 2.5 mV/ms, which sets the dead zone).
    steer_gain : float, mV/ms
        g_s, extra input at an error of 90 degrees or more.
    steer_window_ms : float, ms
        Length of one steering decision.
    max_turn_steps : int
        Largest number of turn steps one command asks for.
    feature_drive : float, mV/ms
        Input to a feature neuron whose feature is seen.
    w_unit : float, mV/ms
        Synaptic current per unit of weight per spike (feature -> choice).
    tau_syn_ms : float, ms
        Decay of the synaptic currents of the choice circuit.
    w_init : float
        The neutral initial weight of every feature.
    w_max : float
        Upper bound of a weight (lower bound 0).
    w_lateral : float, mV/ms
        Mutual inhibition between choice neurons per spike.
    choice_noise : float, mV/ms
        Standard deviation of a per-trial, per-object input to the choice neurons (drawn
        from the FB's generator).
    choice_window_ms : float, ms
        Length of one choice.
    learning_rate : float
        eta of the three-factor rule.
    reward_baseline : float
        R_0: rewards above it strengthen, below it weaken the eligible synapses.
    tau_elig_ms : float, ms
        Time constant of the pre/post traces whose pairings make the eligibility.
    elig_norm : float
        Eligibility (pairings) that counts as fully eligible.
    max_objects : int
        Most objects the choice circuit compares at once.
    dt_ms : float, ms
        Euler step.
    neuron : IzhikevichParams
        Neuron type (class 1: fires at a rate growing from zero with its input).
    """

    steer_offset: float = 2.0  # mV/ms, I_0
    steer_gain: float = param(14.0, gt=0)  # mV/ms, g_s
    steer_window_ms: float = param(150.0, gt=0)  # ms
    max_turn_steps: int = param(3, ge=1)
    feature_drive: float = param(10.0, ge=0)  # mV/ms
    w_unit: float = param(40.0, ge=0)  # mV/ms
    tau_syn_ms: float = param(10.0, gt=0)  # ms
    w_init: float = param(0.5, ge=0)
    w_max: float = param(1.0, gt=0)
    w_lateral: float = param(20.0, ge=0)  # mV/ms
    choice_noise: float = param(0.5, ge=0)  # mV/ms
    choice_window_ms: float = param(150.0, gt=0)  # ms
    learning_rate: float = param(0.1, ge=0)
    reward_baseline: float = 0.5
    tau_elig_ms: float = param(20.0, gt=0)  # ms
    elig_norm: float = param(5.0, gt=0)
    max_objects: int = param(4, ge=1)
    dt_ms: float = param(0.5, gt=0)  # ms
    neuron: IzhikevichParams = field(default=class_1)

    def _check(self) -> None:
        if not self.w_init <= self.w_max:
            raise self.fail(
                f"needs 0 <= w_init <= w_max, got w_init={self.w_init!r}, w_max={self.w_max!r}"
            )


@dataclass(frozen=True)
class SteerCommand:
    """One steering decision.

    Attributes
    ----------
    error : float, rad
        wrap(target bearing - heading), left positive.
    left_spikes, right_spikes : int
        Spike counts of the two steering neurons in the window.
    turn_steps : int
        Signed number of turn steps: > 0 left (counter-clockwise), < 0 right, 0 ahead.
    """

    error: float
    left_spikes: int
    right_spikes: int
    turn_steps: int

    @property
    def direction(self) -> int:
        """+1 turn left, -1 turn right, 0 the target is ahead."""
        return int(np.sign(self.turn_steps))


@dataclass(frozen=True)
class Choice:
    """One visual choice among objects.

    Attributes
    ----------
    index : int or None
        The chosen object (row of the features), None if no choice neuron fired.
    features : ndarray of bool, shape (n_objects, n_features)
    first_spike_ms : ndarray of float, ms, shape (n_objects,)
        Each choice neuron's first spike (NaN if silent).
    eligibility : ndarray of float, shape (n_features,)
        The chosen object's feature -> choice synapses' pairings (zeros without a choice).
    """

    index: int | None
    features: np.ndarray = field(repr=False)
    first_spike_ms: np.ndarray = field(repr=False)
    eligibility: np.ndarray = field(repr=False)


def _features_array(features, n_features: int, max_objects: int) -> np.ndarray:
    f = np.asarray(features)
    if f.ndim != 2 or f.shape[1] != n_features or not 1 <= f.shape[0] <= max_objects:
        raise ValueError(
            f"features must have shape (n_objects, {n_features}) with 1 <= n_objects <= "
            f"{max_objects}, got shape {f.shape}"
        )
    if f.dtype != bool and not np.all(np.isin(f, (0, 1))):
        raise ValueError("features must be booleans (or 0/1)")
    return f.astype(bool)


def build_fb(spec: dict, codeobj_class: type | None) -> Built:
    """Builder of the FB's steering and visual-learning circuits for the runtime runner.

    Parameters
    ----------
    spec : dict
        ``params`` (:class:`FBParams`) and ``n_features`` (visual features per object).
    codeobj_class : type or None
        Brian2's runtime code-object class.

    Returns
    -------
    Built
        Inputs ``steer_I`` (the two steering neurons), ``feature_I`` (feature neurons,
        object-major), ``choice_I`` (choice neurons) in V/s (= mV/ms) and ``w`` (the
        feature -> choice weights, V/s per spike); monitors ``steer`` and ``choice``.
    """
    p = spec["params"]
    ms, mV = b2.ms, b2.mV
    cls = codeobj_class
    clock = b2.Clock(p.dt_ms * ms, name="fb_clock")
    steer_group = make_izhikevich_group(
        2, p.neuron, clock=clock, codeobj_class=cls, name="fb_steer"
    )
    steer_mon = b2.SpikeMonitor(steer_group, codeobj_class=cls, name="fb_steer_spikes")
    n_obj, n_feat = p.max_objects, int(spec["n_features"])
    ns = {"tau_syn": p.tau_syn_ms * ms, "tau_e": p.tau_elig_ms * ms}
    feat_group = make_izhikevich_group(
        n_obj * n_feat, p.neuron, clock=clock, codeobj_class=cls, name="fb_features"
    )
    syn_eqs = "dI_syn/dt = -I_syn/tau_syn : volt/second\n"
    choice_group = make_izhikevich_group(
        n_obj,
        p.neuron,
        extra_equations=syn_eqs,
        extra_current="+ I_syn",
        clock=clock,
        codeobj_class=cls,
        name="fb_choice",
    )
    choice_group.namespace.update(ns)
    s_fc = b2.Synapses(
        feat_group,
        choice_group,
        model="""w : volt/second
        elig : 1
        dapre/dt = -apre/tau_e : 1 (event-driven)
        dapost/dt = -apost/tau_e : 1 (event-driven)
        """,
        on_pre="I_syn_post += w\napre += 1\nelig += apost",
        on_post="apost += 1\nelig += apre",
        clock=clock,
        codeobj_class=cls,
        namespace=ns,
        name="fb_feature_choice",
    )
    pre = np.arange(n_obj * n_feat)
    s_fc.connect(i=pre, j=pre // n_feat)
    s_cc = b2.Synapses(
        choice_group,
        choice_group,
        on_pre="I_syn_post -= w_lat",
        clock=clock,
        codeobj_class=cls,
        namespace={"w_lat": p.w_lateral * mV / ms},
        name="fb_choice_choice",
    )
    s_cc.connect(condition="i != j")
    choice_mon = b2.SpikeMonitor(choice_group, codeobj_class=cls, name="fb_choice_spikes")
    net = b2.Network(steer_group, steer_mon, feat_group, choice_group, s_fc, s_cc, choice_mon)
    inputs = {
        "steer_I": (steer_group, "I"),
        "feature_I": (feat_group, "I"),
        "choice_I": (choice_group, "I"),
        "w": (s_fc, "w"),
    }
    objects = {
        "steer": steer_group,
        "features": feat_group,
        "choice": choice_group,
        "feature_choice": s_fc,
    }
    return Built(
        net,
        p.choice_window_ms * ms,
        inputs,
        {"steer": steer_mon, "choice": choice_mon},
        objects=objects,
    )


class FanShapedBody:
    """The FB: steering towards a remembered bearing, and learning which colour pays.

    Parameters
    ----------
    params : FBParams, optional
    seed : int or numpy.random.Generator, optional
        Draws the per-trial choice noise and breaks exact ties.
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    features : tuple of str
        Names of the visual features (default: red, blue).
    """

    def __init__(
        self,
        params: FBParams | None = None,
        *,
        seed: int | np.random.Generator | None = None,
        engine: str | None = None,
        features: tuple[str, ...] = FEATURES,
    ) -> None:
        self.params = FBParams() if params is None else params
        if not isinstance(self.params, FBParams):
            raise ValueError(f"params must be FBParams, got {params!r}")
        if len(features) < 1 or len(set(features)) != len(features):
            raise ValueError(f"features must be distinct names, got {features!r}")
        self.features = tuple(features)
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        # The engine gives the runner: the runtime target it runs stepped circuits on.
        runs_on = _engine.get_engine(engine)
        self.engine = runs_on.runtime()
        self.weights = np.full(len(self.features), self.params.w_init, dtype=float)
        spec = {"params": self.params, "n_features": len(self.features)}
        # Stepped in short runs from Python: compiled quickly (see RuntimeRunner).
        self._runner = runs_on.runtime_runner(build_fb, spec, quick_compile=True)
        self.net = self._runner.built.network
        objs = self._runner.built.objects
        self.steer_group, self.feat_group, self.choice_group = (
            objs["steer"],
            objs["features"],
            objs["choice"],
        )
        self.s_fc = objs["feature_choice"]
        self.steer_mon, self.choice_mon = (
            self._runner.built.monitors["steer"],
            self._runner.built.monitors["choice"],
        )

    def __repr__(self) -> str:
        w = ", ".join(f"{n}={v:.2f}" for n, v in zip(self.features, self.weights, strict=True))
        return f"FanShapedBody({w}, engine={self.engine!r})"

    def reset(self) -> None:
        """Back to neutral weights (what visual learning learned is forgotten)."""
        self.weights[:] = self.params.w_init

    # --- orientation control -----------------------------------------------------------
    def steering_currents(self, error_rad: float) -> tuple[float, float]:
        """(I_L, I_R) in mV/ms for a bearing error (rad, left positive)."""
        p = self.params
        half = math.pi / 2
        left = p.steer_offset + p.steer_gain * min(max(error_rad, 0.0), half) / half
        right = p.steer_offset + p.steer_gain * min(max(-error_rad, 0.0), half) / half
        return left, right

    def steer(self, target_bearing_rad: float, heading_rad: float = 0.0) -> SteerCommand:
        """Compare the remembered target bearing with the heading; return a turn command.

        Parameters
        ----------
        target_bearing_rad : float, rad
            The target's remembered bearing (from the EB), in the same frame as the heading.
        heading_rad : float, rad
            The current heading (0 when the bearing is relative to the body).

        Raises
        ------
        ValueError
            If either angle is not finite.
        """
        for name, v in (("target_bearing_rad", target_bearing_rad), ("heading_rad", heading_rad)):
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float | np.floating)
                or not math.isfinite(v)
            ):
                raise ValueError(f"{name} must be a finite number of radians, got {name}={v!r}")
        p = self.params
        err = float(wrap_angle(float(target_bearing_rad) - float(heading_rad)))
        left, right = self.steering_currents(err)
        mV, ms = b2.mV, b2.ms
        self._runner.run(
            {"steer_I": np.array([left, right]) * mV / ms, "feature_I": 0 * mV / ms},
            duration=p.steer_window_ms * ms,
        )
        counts = np.bincount(np.asarray(self.steer_mon.i[:], dtype=int), minlength=2)
        diff = int(counts[0]) - int(counts[1])
        steps = int(np.sign(diff)) * min(abs(diff), p.max_turn_steps)
        return SteerCommand(err, int(counts[0]), int(counts[1]), steps)

    # --- visual learning -----------------------------------------------------------------
    def choose(self, features) -> Choice:
        """Choose one of the visible objects from their features.

        Parameters
        ----------
        features : array_like of bool, shape (n_objects, n_features)
            Which features (in the order of ``self.features``) each object shows.

        Returns
        -------
        Choice
        """
        p = self.params
        f = _features_array(features, len(self.features), p.max_objects)
        n_obj, n_feat = f.shape[0], len(self.features)
        mV, ms = b2.mV, b2.ms
        drive = np.zeros((p.max_objects, n_feat))
        drive[:n_obj] = f * p.feature_drive
        noise = np.zeros(p.max_objects)
        noise[:n_obj] = p.choice_noise * self.rng.standard_normal(n_obj)
        self._runner.run(
            {
                "steer_I": 0 * mV / ms,
                "feature_I": drive.ravel() * mV / ms,
                "choice_I": noise * mV / ms,
                "w": np.tile(self.weights, p.max_objects) * p.w_unit * mV / ms,
            },
            duration=p.choice_window_ms * ms,
        )
        i = np.asarray(self.choice_mon.i[:], dtype=int)
        t = np.asarray(self.choice_mon.t[:] / ms, dtype=float)
        first = np.full(n_obj, np.nan)
        for o in range(n_obj):
            if np.any(i == o):
                first[o] = t[i == o].min()
        index = None
        if np.isfinite(first).any():
            best = np.flatnonzero(first == np.nanmin(first))
            index = int(best[0] if best.size == 1 else self.rng.choice(best))
        elig = np.zeros(n_feat)
        if index is not None:
            e = np.asarray(self.s_fc.elig[:], dtype=float).reshape(p.max_objects, n_feat)
            elig = e[index].copy()
        return Choice(index, f, first, elig)

    def reinforce(self, choice: Choice, reward: float) -> np.ndarray:
        """Three-factor update of the feature weights after a choice's outcome.

        Parameters
        ----------
        choice : Choice
            From :meth:`choose`.
        reward : float, in [0, 1]
            1 for a reward, 0 for none.

        Returns
        -------
        ndarray, shape (n_features,)
            The new weights (also ``self.weights``).
        """
        if not isinstance(choice, Choice):
            raise ValueError(f"choice must be a Choice, got {choice!r}")
        if isinstance(reward, bool):
            reward = float(reward)
        if not isinstance(reward, int | float | np.floating) or not 0.0 <= reward <= 1.0:
            raise ValueError(f"reward must be a number in [0, 1], got reward={reward!r}")
        p = self.params
        if choice.index is None:
            return self.weights.copy()
        e = np.minimum(choice.eligibility / p.elig_norm, 1.0)
        self.weights = np.clip(
            self.weights + p.learning_rate * (reward - p.reward_baseline) * e, 0.0, p.w_max
        )
        return self.weights.copy()
