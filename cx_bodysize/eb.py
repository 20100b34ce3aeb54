"""Ellipsoid body: a ring attractor that remembers a target's bearing (paper Fig. 1).

The paper's Fig. 1 gives the ellipsoid body (EB) "the formation of spatial memory". Here
it is a ring of ``n_columns`` Izhikevich class-1 neurons (the fly's E-PG neurons, one per
wedge of the EB) that holds a bump of activity at the remembered bearing of a target,
relative to the body, and two shift populations (the fly's P-EN neurons) that move the
bump when the robot turns, so the remembered bearing stays right while the target is out
of view [Seelig & Jayaraman 2015; Turner-Evans et al. 2017; Green et al. 2017]::

    E-PG_i:  dv/dt = izhikevich(v, u) + I_cue,i + I_rec,i + I_shift,i + sigma xi_i(t)
             I_rec,i   = sum_j (J_E exp(kappa (cos(theta_i - theta_j) - 1)) - J_I) s_j
             I_cue,i   = A_cue exp(kappa_cue (cos(theta_i - theta_cue) - 1))   (cue on)
    P-EN_i^{L,R}: driven one-to-one by E-PG_i and by the turn drive of its side; each
             projects back to the E-PG ring around column i -/+ 1, so while one side is
             driven the bump is pushed one way.

``s_j`` is neuron j's synaptic gating, decaying with ``tau_syn_ms`` and rising by
alpha (1 - s_j) per spike (saturating, NMDA-like). Local excitation with broad inhibition makes the silent
ring and a ring with one bump both stable: a cue starts a bump, which stays when the cue
ends. The bearing is decoded by the population vector of E-PG spike counts in a sliding
window.

Sign convention: bearings and turns are in radians, counter-clockwise (to the left)
positive, bearings relative to the robot's heading in (-pi, pi]. When the robot turns by
``+delta`` the target's relative bearing changes by ``-delta``; :meth:`EllipsoidBody.rotate`
takes the robot's turn and moves the bump the opposite way.

See ``docs/central_complex.md`` for the parameters, why, and the measured drift and
rotation error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import brian2 as b2
import numpy as np

from cx_bodysize import engine as _engine
from cx_bodysize.engine.network import Built
from cx_bodysize.neurons import IzhikevichParams, make_izhikevich_group
from cx_bodysize.validation import Validated, param

__all__ = [
    "ring_neuron",
    "EBParams",
    "EBRecord",
    "EllipsoidBody",
    "build_eb",
    "wrap_angle",
    "population_vector",
]


#: The E-PG / P-EN neuron: Izhikevich's class-1 excitable neuron [Izhikevich 2004, Fig. 1G]
#: with its spike-triggered adaptation cut from d = 6 to d = 1 mV/ms. With the full
#: adaptation a bump tires where it is and travels round the ring (measured: about
#: 370 deg/s); with d = 1 it still starts at a low rate and stays where it is put.
ring_neuron = IzhikevichParams(
    a=0.02, b=-0.1, c_mV=-55.0, d=1.0, v0_mV=-60.0, bias=0.0, p1=4.1, p0=108.0, name="eb_class_1"
)


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles (rad) into (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    out = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return float(out) if out.ndim == 0 else out


def population_vector(counts: np.ndarray, angles: np.ndarray) -> tuple[float, float]:
    """Population vector of spike counts.

    Parameters
    ----------
    counts : ndarray, shape (n,)
        Spike counts (or rates) of the columns.
    angles : ndarray of float, rad, shape (n,)
        Preferred bearing of each column.

    Returns
    -------
    bearing : float, rad, in (-pi, pi]
        Angle of the vector sum, NaN when all counts are zero.
    length : float
        Its length over the total count, in [0, 1] (1: all spikes in one column).
    """
    c = np.asarray(counts, dtype=float)
    total = float(c.sum())
    if total <= 0:
        return math.nan, 0.0
    z = np.sum(c * np.exp(1j * np.asarray(angles, dtype=float)))
    return float(wrap_angle(np.angle(z))), float(abs(z) / total)


@dataclass(frozen=True)
class EBParams(Validated):
    """Parameters of the EB ring attractor.

    Currents are in mV/ms (the Izhikevich model's unit of input); the class-1 neuron
    starts firing near 2.5 mV/ms and then fires at about 3 Hz per mV/ms.

    Attributes
    ----------
    n_columns : int
        E-PG neurons (wedges) around the ring; each shift side has as many P-EN neurons.
    j_exc : float, mV/ms
        J_E, peak recurrent excitation between E-PG neurons of one column per spike.
    kappa : float
        Concentration of the recurrent excitation (von Mises): its width is about
        1/sqrt(kappa) rad.
    j_inh : float, mV/ms
        J_I, uniform inhibition from every E-PG neuron to every other per spike (the fly's
        ring neurons / Delta7 inhibition, lumped).
    tau_syn_ms : float, ms
        Decay of the synaptic gating s (slow, NMDA-like: it smooths the spiking and so
        holds the bump).
    tau_pen_ms : float, ms
        Decay of the P-EN gating: short, so the push on the bump ends with the turn.
    gating_alpha : float, in (0, 1]
        Rise of the gating per spike, s <- s + alpha (1 - s): saturating, so the bump's
        rate is bounded.
    cue_amp : float, mV/ms
        A_cue, peak of the visual cue current.
    cue_kappa : float
        kappa_cue, concentration of the cue.
    w_epg_pen : float, mV/ms
        E-PG_i -> P-EN_i (both sides), per spike.
    pen_bias : float, mV/ms
        Bias of the P-EN neurons (negative: silent unless both the bump and a turn drive
        them).
    turn_drive : float, mV/ms
        Current into the P-EN neurons of the side that is turning.
    j_pen : float, mV/ms
        Peak of the P-EN -> E-PG projection per spike, centred one column over.
    pen_kappa : float
        Concentration of the P-EN -> E-PG projection.
    turn_speed_deg_s : float, deg/s
        The robot's turning speed (for the record: the P-EN drive's duration comes from the
        calibration below).
    shift_table_ms, shift_table_deg : tuple of float
        The P-EN transfer function: how far (deg) the bump moves when one side is driven
        for each duration (ms). A turn of ``delta`` drives the P-EN side for the duration
        that this table, inverted, gives for ``|delta|``. Increasing, starting at (0, 0).
        The last point (2 s, 140 deg) is extrapolated at the measured 58 deg/s.
    noise_sigma : float, mV/ms
        Standard deviation of the independent noise current of each E-PG neuron (1 ms
        samples).
    bias_jitter : float, mV/ms
        Standard deviation of a fixed per-neuron bias (heterogeneity), drawn from the seed.
    decode_window_ms : float, ms
        Sliding window of the population vector.
    min_spikes : int
        Fewest E-PG spikes in the window for a bump to count as present.
    dt_ms : float, ms
        Euler step.
    neuron : IzhikevichParams
        The neuron type of E-PG and P-EN neurons.
    """

    n_columns: int = param(32, ge=8)
    j_exc: float = param(8.0, gt=0)  # mV/ms, J_E
    kappa: float = param(4.0, gt=0)
    j_inh: float = param(3.5, ge=0)  # mV/ms, J_I
    tau_syn_ms: float = param(100.0, gt=0)  # ms
    gating_alpha: float = param(0.5, gt=0, le=1)
    tau_pen_ms: float = param(20.0, gt=0)  # ms
    cue_amp: float = param(8.0, gt=0)  # mV/ms, A_cue
    cue_kappa: float = param(4.0, gt=0)
    w_epg_pen: float = param(5.0, gt=0)  # mV/ms
    pen_bias: float = -3.0  # mV/ms
    turn_drive: float = param(4.5, gt=0)  # mV/ms
    j_pen: float = param(8.0, gt=0)  # mV/ms
    pen_kappa: float = param(4.0, gt=0)
    turn_speed_deg_s: float = param(100.0, gt=0)  # deg/s
    #: Measured shift of the bump (deg) after driving one P-EN side for each duration
    #: (ms), mean of 6 bearings/directions, seed 3 (``EllipsoidBody.calibrate_rotation``).
    shift_table_ms: tuple = param(
        (0.0, 100.0, 200.0, 400.0, 800.0, 1200.0, 2000.0), ge=0, min_items=2, increasing=True
    )
    shift_table_deg: tuple = param(
        (0.0, 25.1, 26.6, 42.4, 70.7, 93.3, 140.0), ge=0, min_items=2, increasing=True
    )
    noise_sigma: float = param(0.5, ge=0)  # mV/ms
    bias_jitter: float = param(0.05, ge=0)  # mV/ms
    decode_window_ms: float = param(100.0, gt=0)  # ms
    min_spikes: int = param(5, ge=1)
    dt_ms: float = param(0.5, gt=0, le=1.0)  # ms
    neuron: IzhikevichParams = field(default=ring_neuron)

    def _check(self) -> None:
        ms_t, deg_t = self.shift_table_ms, self.shift_table_deg
        if len(ms_t) != len(deg_t) or ms_t[0] != 0 or deg_t[0] != 0:
            raise self.fail(
                "needs shift_table_ms and shift_table_deg of one length, both from 0, got "
                f"{ms_t!r} and {deg_t!r}"
            )

    @property
    def angles(self) -> np.ndarray:
        """Preferred bearing of each column, rad, shape (n_columns,), in (-pi, pi]."""
        return wrap_angle(2.0 * np.pi * np.arange(self.n_columns) / self.n_columns)


@dataclass(frozen=True)
class EBRecord:
    """What one EB run did.

    Attributes
    ----------
    t_start_ms, t_end_ms : float, ms
        The run's span on the EB's own clock (which runs on from one run to the next).
    bearing : float, rad
        Decoded bearing at the end of the run (NaN if there is no bump).
    strength : float, in [0, 1]
        Population-vector length over the spike count.
    n_spikes : int
        E-PG spikes in the decoding window.
    """

    t_start_ms: float
    t_end_ms: float
    bearing: float
    strength: float
    n_spikes: int

    @property
    def has_bump(self) -> bool:
        """Whether a bump was present at the end of the run."""
        return math.isfinite(self.bearing)


def _validate_bearing(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{name} must be a finite number of radians, got {name}={value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number of radians, got {name}={value!r}")
    return float(value)


def _validate_duration(duration_ms: float) -> float:
    if (
        isinstance(duration_ms, bool)
        or not isinstance(duration_ms, int | float | np.floating | np.integer)
        or not math.isfinite(duration_ms)
        or duration_ms <= 0
    ):
        raise ValueError(
            f"duration_ms must be a positive finite number of ms, got duration_ms={duration_ms!r}"
        )
    return float(duration_ms)


_NOISE_BANK_MS = 4096  # length of the noise bank, ms


def build_eb(spec: dict, codeobj_class: type | None) -> Built:
    """Builder of the EB ring attractor for the engine's runtime runner.

    Parameters
    ----------
    spec : dict
        ``params`` (:class:`EBParams`), ``noise_bank`` (standard normal samples, shape
        (4096, n_columns), one per ms and column) and ``bias_jitter`` (standard normal, shape
        (n_columns,)), drawn by the caller from its generator.
    codeobj_class : type or None
        Brian2's runtime code-object class.

    Returns
    -------
    Built
        Inputs ``cue`` (E-PG cue current, mV/ms = V/s, per column), ``turn`` (P-EN turn
        drive per neuron, V/s) and ``t_off`` (the noise bank's offset, s); monitor ``epg``.
    """
    p, n = spec["params"], spec["params"].n_columns
    ms, mV = b2.ms, b2.mV
    cls = codeobj_class
    theta = p.angles
    clock = b2.Clock(p.dt_ms * ms, name="eb_clock")
    noise = b2.TimedArray(
        np.asarray(spec["noise_bank"]) * p.noise_sigma * mV / ms, dt=1 * ms, name="eb_noise"
    )
    ns = {"tau_syn": p.tau_syn_ms * ms, "eb_noise": noise, "T_bank": _NOISE_BANK_MS * ms}
    # Each neuron's synaptic gating s (the fraction of its open NMDA-like channels)
    # decays with tau_syn and rises by alpha (1 - s) per spike: it saturates, which
    # bounds the bump's rate (Wang 1999; Compte et al. 2000).
    epg_eqs = """
    ds/dt = -s/tau_syn : 1
    I_ee : volt/second
    I_pe : volt/second
    t_off : second (shared)
    """
    epg = make_izhikevich_group(
        n,
        p.neuron,
        extra_equations=epg_eqs,
        extra_current="+ I_ee + I_pe + eb_noise((t + t_off) % T_bank, i)",
        clock=clock,
        codeobj_class=cls,
        name="eb_epg",
    )
    epg.namespace.update(ns)
    epg.I_bias = (p.neuron.bias + p.bias_jitter * np.asarray(spec["bias_jitter"])) * mV / ms
    pen_eqs = """
    ds/dt = -s/tau_syn : 1
    I_ep : volt/second
    """
    pen = make_izhikevich_group(
        2 * n,
        p.neuron,
        extra_equations=pen_eqs,
        extra_current="+ I_ep",
        clock=clock,
        codeobj_class=cls,
        name="eb_pen",
    )
    pen.namespace.update({**ns, "tau_syn": p.tau_pen_ms * ms})
    pen.I_bias = (p.neuron.bias + p.pen_bias) * mV / ms
    gate = {"alpha": p.gating_alpha}
    g_epg = b2.Synapses(
        epg,
        epg,
        on_pre="s_post += alpha*(1 - s_post)",
        clock=clock,
        codeobj_class=cls,
        namespace=gate,
        name="eb_epg_gate",
    )
    g_epg.connect(j="i")
    g_pen = b2.Synapses(
        pen,
        pen,
        on_pre="s_post += alpha*(1 - s_post)",
        clock=clock,
        codeobj_class=cls,
        namespace=gate,
        name="eb_pen_gate",
    )
    g_pen.connect(j="i")
    diff = theta[:, None] - theta[None, :]  # post i, pre j
    w_ee = p.j_exc * np.exp(p.kappa * (np.cos(diff) - 1.0)) - p.j_inh
    j = np.arange(n)
    post_i, pre_j = np.meshgrid(j, j, indexing="ij")
    s_ee = b2.Synapses(
        epg,
        epg,
        model="w : volt/second\nI_ee_post = w*s_pre : volt/second (summed)",
        clock=clock,
        codeobj_class=cls,
        name="eb_epg_epg",
    )
    s_ee.connect(i=pre_j.ravel(), j=post_i.ravel())
    s_ee.w = w_ee.ravel() * mV / ms
    s_ep = b2.Synapses(
        epg,
        pen,
        model="w : volt/second\nI_ep_post = w*s_pre : volt/second (summed)",
        clock=clock,
        codeobj_class=cls,
        name="eb_epg_pen",
    )
    s_ep.connect(i=np.concatenate([j, j]), j=np.concatenate([j, j + n]))
    s_ep.w = p.w_epg_pen * mV / ms
    # P-EN "left" (index j) pushes the bump one column down, "right" (n + j) one up.
    step = 2.0 * np.pi / n
    w_l = p.j_pen * np.exp(p.pen_kappa * (np.cos(diff + step) - 1.0))  # centred at j - 1
    w_r = p.j_pen * np.exp(p.pen_kappa * (np.cos(diff - step) - 1.0))  # centred at j + 1
    s_pe = b2.Synapses(
        pen,
        epg,
        model="w : volt/second\nI_pe_post = w*s_pre : volt/second (summed)",
        clock=clock,
        codeobj_class=cls,
        name="eb_pen_epg",
    )
    s_pe.connect(
        i=np.concatenate([pre_j.ravel(), n + pre_j.ravel()]),
        j=np.concatenate([post_i.ravel(), post_i.ravel()]),
    )
    s_pe.w = np.concatenate([w_l.ravel(), w_r.ravel()]) * mV / ms
    mon = b2.SpikeMonitor(epg, codeobj_class=cls, name="eb_spikes")
    net = b2.Network(epg, pen, g_epg, g_pen, s_ee, s_ep, s_pe, mon)
    return Built(
        net,
        0 * ms,
        {"cue": (epg, "I"), "turn": (pen, "I"), "t_off": (epg, "t_off")},
        {"epg": mon},
        objects={"epg": epg, "pen": pen, "clock": clock},
    )


class EllipsoidBody:
    """The EB ring attractor as one Brian2 network, run phase by phase.

    Parameters
    ----------
    params : EBParams, optional
    seed : int or numpy.random.Generator, optional
        Draws the per-neuron bias jitter and the noise currents.
    engine : {"auto", "standalone", "runtime", "numpy", "cython"}, optional
        See :mod:`cx_bodysize.engine`.

    Notes
    -----
    The network is built once; :meth:`reset` restores the silent ring. Each phase (a cue,
    a hold, a turn) is one Brian2 run with per-run constant inputs, so a whole turn or a
    whole memory interval costs one run. The noise is a fixed bank of 1 ms samples (drawn
    from the seed) read from a random offset per run, so its code is compiled once.

    Examples
    --------
    >>> eb = EllipsoidBody(seed=0)
    >>> eb.cue(math.radians(45), 500.0).bearing      # doctest: +SKIP
    0.78...
    >>> eb.rotate(math.radians(30)).bearing          # the robot turned left by 30 deg  # doctest: +SKIP
    0.27...
    """

    _NOISE_BANK_MS = _NOISE_BANK_MS

    def __init__(
        self,
        params: EBParams | None = None,
        *,
        seed: int | np.random.Generator | None = None,
        engine: str | None = None,
    ) -> None:
        self.params = EBParams() if params is None else params
        if not isinstance(self.params, EBParams):
            raise ValueError(f"params must be EBParams, got {params!r}")
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        # The engine gives the runner: the runtime target it runs stepped circuits on.
        runs_on = _engine.get_engine(engine)
        self.engine = runs_on.runtime()
        n = self.params.n_columns
        # The noise bank and the per-neuron bias jitter are drawn here, from the EB's own
        # generator, and handed to the builder (the run offsets come later from it too).
        bank = self.rng.standard_normal((_NOISE_BANK_MS, n))
        jitter = self.rng.standard_normal(n)
        spec = {"params": self.params, "noise_bank": bank, "bias_jitter": jitter}
        # Stepped in short runs from Python: compiled quickly (see RuntimeRunner).
        self._runner = runs_on.runtime_runner(build_eb, spec, quick_compile=True)
        objs = self._runner.built.objects
        self.net = self._runner.built.network
        self.epg, self.pen, self.mon = objs["epg"], objs["pen"], self._runner.built.monitors["epg"]
        self.last: EBRecord | None = None

    def __repr__(self) -> str:
        b = (
            "none"
            if self.last is None or not self.last.has_bump
            else f"{math.degrees(self.last.bearing):.1f} deg"
        )
        return f"EllipsoidBody(n_columns={self.params.n_columns}, bump={b}, engine={self.engine!r})"

    # --- running -----------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the silent ring (no bump), clock and spike record cleared."""
        self._runner.reset()
        self.last = None

    @property
    def time_ms(self) -> float:
        """The EB's clock, ms since the last reset."""
        return float(self.net.t / b2.ms)

    def cue_current(self, bearing_rad: float) -> np.ndarray:
        """The cue's current per column for a target at ``bearing_rad``, mV/ms, shape (n,)."""
        p = self.params
        b = _validate_bearing("bearing_rad", bearing_rad)
        return p.cue_amp * np.exp(p.cue_kappa * (np.cos(p.angles - b) - 1.0))

    def run(
        self, duration_ms: float, *, cue_bearing_rad: float | None = None, turn_direction: int = 0
    ) -> EBRecord:
        """Run one phase with constant inputs.

        Parameters
        ----------
        duration_ms : float, ms, > 0
        cue_bearing_rad : float, rad, optional
            Bearing of a visual cue shown for the whole phase; None for no cue.
        turn_direction : {-1, 0, 1}
            +1 while the robot turns left (counter-clockwise), -1 right, 0 not turning.

        Raises
        ------
        ValueError
            For a non-finite cue bearing or duration, or a bad turn direction.
        """
        d = _validate_duration(duration_ms)
        p, n = self.params, self.params.n_columns
        cue = np.zeros(n) if cue_bearing_rad is None else self.cue_current(cue_bearing_rad)
        if turn_direction not in (-1, 0, 1):
            raise ValueError(f"turn_direction must be -1, 0 or 1, got {turn_direction!r}")
        drive = np.zeros(2 * n)
        if turn_direction > 0:  # robot turns left: targets move right, bump down
            drive[:n] = p.turn_drive
        elif turn_direction < 0:
            drive[n:] = p.turn_drive
        t_off = float(self.rng.uniform(0, _NOISE_BANK_MS)) * b2.ms
        t_start = self.time_ms
        mV, ms = b2.mV, b2.ms
        self._runner.run(
            {"cue": cue * mV / ms, "turn": drive * mV / ms, "t_off": t_off},
            duration=round(d / p.dt_ms) * p.dt_ms * ms,
            reset=False,
        )
        self.last = self._decode(t_start)
        return self.last

    def cue(self, bearing_rad: float, duration_ms: float = 500.0) -> EBRecord:
        """Show a visual cue at ``bearing_rad`` (rad, relative to the heading) for ``duration_ms``.

        Raises
        ------
        ValueError
            If ``bearing_rad`` is not a finite number.
        """
        return self.run(duration_ms, cue_bearing_rad=_validate_bearing("bearing_rad", bearing_rad))

    def hold(self, duration_ms: float) -> EBRecord:
        """Run with no input for ``duration_ms`` (ms): the bump must hold (memory)."""
        return self.run(duration_ms)

    def rotate(self, turn_rad: float) -> EBRecord:
        """The robot turned in place by ``turn_rad`` (rad, left positive): shift the bump.

        The P-EN side of the turn is driven for the duration that the calibration table
        (``EBParams.shift_table_*``) gives for ``|turn_rad|``; the bump moves by about
        ``-turn_rad``.
        """
        t = _validate_bearing("turn_rad", turn_rad)
        p = self.params
        duration = float(
            np.interp(abs(math.degrees(t)), p.shift_table_deg, p.shift_table_ms, right=np.nan)
        )
        if not math.isfinite(duration):  # beyond the table: extend at its last slope
            slope = (p.shift_table_ms[-1] - p.shift_table_ms[-2]) / (
                p.shift_table_deg[-1] - p.shift_table_deg[-2]
            )
            duration = p.shift_table_ms[-1] + slope * (abs(math.degrees(t)) - p.shift_table_deg[-1])
        if duration < self.params.dt_ms:
            return self.last if self.last is not None else self._decode(self.time_ms)
        return self.run(duration, turn_direction=1 if t > 0 else -1)

    def calibrate_rotation(
        self, durations_ms=(100.0, 200.0, 400.0, 800.0, 1200.0), bearings_deg=(0.0, 100.0, -60.0)
    ) -> np.ndarray:
        """Measure the bump's shift (deg) for each P-EN drive duration, both directions.

        Returns the mean shift per duration, shape (len(durations_ms),); the ring is reset
        before and after. This is how ``EBParams.shift_table_deg`` was measured.
        """
        out = []
        for d_ms in durations_ms:
            shifts = []
            for b in bearings_deg:
                for direction in (1, -1):
                    self.reset()
                    self.cue(math.radians(b), 500.0)
                    r0 = self.hold(200.0)
                    self.run(d_ms, turn_direction=direction)
                    r2 = self.hold(200.0)
                    shifts.append(-direction * math.degrees(wrap_angle(r2.bearing - r0.bearing)))
            out.append(float(np.mean(shifts)))
        self.reset()
        return np.array(out)

    # --- reading out -------------------------------------------------------------------
    def spikes(self) -> tuple[np.ndarray, np.ndarray]:
        """All E-PG spikes since the last reset: (column indices, times in ms)."""
        return np.asarray(self.mon.i[:], dtype=int), np.asarray(self.mon.t[:] / b2.ms, dtype=float)

    def decode(
        self, t_end_ms: float | None = None, window_ms: float | None = None
    ) -> tuple[float, float, int]:
        """Population-vector bearing of the E-PG spikes in a window ending at ``t_end_ms``.

        Returns
        -------
        bearing : float, rad (NaN without a bump)
        strength : float, in [0, 1]
        n_spikes : int
        """
        p = self.params
        t_end = self.time_ms if t_end_ms is None else float(t_end_ms)
        w = p.decode_window_ms if window_ms is None else float(window_ms)
        i, t = self.spikes()
        sel = (t > t_end - w) & (t <= t_end)
        counts = np.bincount(i[sel], minlength=p.n_columns)
        n_spk = int(counts.sum())
        if n_spk < p.min_spikes:
            return math.nan, 0.0, n_spk
        bearing, strength = population_vector(counts, p.angles)
        return bearing, strength, n_spk

    def decode_trace(self, step_ms: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
        """The decoded bearing over the whole record: (times in ms, bearings in rad, NaN without bump)."""
        times = np.arange(self.params.decode_window_ms, self.time_ms + 1e-9, step_ms)
        bearings = np.array([self.decode(t)[0] for t in times])
        return times, bearings

    def _decode(self, t_start: float) -> EBRecord:
        bearing, strength, n_spk = self.decode()
        return EBRecord(t_start, self.time_ms, bearing, strength, n_spk)

    @property
    def bearing(self) -> float:
        """The remembered bearing after the last run, rad (NaN without a bump)."""
        return math.nan if self.last is None else self.last.bearing
