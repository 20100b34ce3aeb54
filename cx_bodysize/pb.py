"""Protocerebral bridge: the parallax distance network (Section III of the paper).

Two layers of N class-2 Izhikevich neurons turn a pair of parallax angles (alpha at t1,
beta at t2) into the index of one winning layer-2 neuron, whose gain G_i brackets the
distance k = D/E of Eq. 1.

Layer 1
    At t1 the visual afferent inhibits every layer-1 neuron with gain sin(alpha); at t2 it
    excites neuron i with gain G_i sin(beta - alpha), where G_i = 0.05 (i - 1) + 1 (Eq. 2).
    Neuron i is driven past threshold exactly when G_i sin(beta - alpha) > sin(alpha),
    that is when G_i > k: the array splits into a silent low part and a firing high part.
Layer 2
    Neuron j gets W_exc = 2 from layer-1 neuron j and W_inh = -1 from layer-1 neurons
    j - 1 and j + 1, so only the neuron at the boundary of layer-1 activity has a net
    positive drive (2 - 1); inside the firing part the drive cancels (2 - 1 - 1) and in
    the silent part it is absent. The last neuron has no neighbour j + 1, so the paper
    gives it W_inh = -3 from layer-1 neuron N - 1 (2 - 3 < 0). Adjacent layer-2 neurons
    also inhibit each other with -1, which makes the first to fire the only one.
Decoding
    With 0-based indices (neuron w has the gain G[w] = 0.05 w + 1, the paper's G_i for
    i = w + 1), the winner w marks G[w-1] < k < G[w], so k is decoded as G[w] - step/2.
    w = 0 means k < G[0] and no winner (w = -1) means k > G[N-1]: both are out of range,
    k = NaN.

See ``docs/model.md`` for how the paper's relative weights map onto currents, and why.
"""

from __future__ import annotations

import importlib
import logging
import math
import sys
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import brian2 as b2
import numpy as np

from cx_bodysize import engine as _engine
from cx_bodysize.engine.network import Built
from cx_bodysize.engine.scheduler import BatchScheduler
from cx_bodysize.geometry import angle_type_problem, parallax_ratio, validate_angles
from cx_bodysize.neurons import IzhikevichParams, class_2, make_izhikevich_group
from cx_bodysize.validation import ParamError, Validated, from_dict, param, to_dict

_log = logging.getLogger(__name__)

__all__ = [
    "MAX_N",
    "MAX_STEPS",
    "ParallaxParams",
    "ParallaxEstimate",
    "ParallaxBatch",
    "ParallaxNetwork",
    "validate_angle_arrays",
]


#: Largest N (neurons per layer): 20,000 neurons and about 50,000 synapses per estimate,
#: k resolved up to G_N = 500.95 at the paper's step. A larger network is refused before
#: anything is built; past it, the work and memory of one estimate grow without use.
MAX_N = 10_000
#: Most time steps (``window_ms / dt_ms``) in one decision window (the paper's: 500).
MAX_STEPS = 1_000_000


@dataclass(frozen=True)
class ParallaxParams(Validated):
    """Parameters of the parallax distance network.

    The paper fixes N, the gains and the relative weights; the current scales are ours,
    chosen by measured decoding accuracy (``docs/model.md``, "From weights to currents").

    Attributes
    ----------
    n : int
        N, neurons per layer (paper: 90), in [3, ``MAX_N``] (10,000).
    gain_offset : float
        G_1, the first neuron's gain (Eq. 2: 1).
    gain_step : float
        Increment of G_i per neuron (Eq. 2: 0.05). The network resolves k from G_1 to G_N.
    w_exc : float
        W_exc, layer-1 neuron j -> layer-2 neuron j (paper: 2).
    w_inh : float
        W_inh, layer-1 neurons j -+ 1 -> layer-2 neuron j (paper: -1).
    w_inh_last : float
        Layer-1 neuron N - 1 -> layer-2 neuron N (paper: -3).
    w_lateral : float
        Adjacent layer-2 neurons, both ways (paper: "the same weights", -1).
    input_scale : float, mV/ms
        Current of the visual afferent per unit of gain: the inhibition at t1 is
        ``input_scale * sin(alpha)``, the excitation at t2 ``input_scale * G_i sin(beta-alpha)``.
    layer1_offset : float, mV/ms
        Added to the class-2 bias (-0.5 mV/ms) of layer 1.
    weight_unit : float, mV/ms
        Synaptic current per unit of weight (one spike through W_exc = 2 adds 2 units).
    tau_syn_ms : float, ms
        Decay of the layer-2 synaptic current.
    tau_in_ms : float, ms
        Rise time of each visual afferent current after its onset.
    t1_ms, t2_ms : float, ms
        Onsets of the inhibitory (alpha) and excitatory (beta) afferents.
    window_ms : float, ms
        Length of one decision; layer-1 neurons fire at most once in it.
    dt_ms : float, ms
        Euler time step; a window holds at most ``MAX_STEPS`` (1,000,000) of them.
    neuron : IzhikevichParams
        Neuron type of both layers (the paper: Izhikevich class II).
    """

    n: int = param(90, ge=3)  # N
    gain_offset: float = param(1.0, gt=0)  # G_1
    gain_step: float = param(0.05, gt=0)  # G_{i+1} - G_i
    w_exc: float = param(2.0, gt=0)  # W_exc
    w_inh: float = param(-1.0, le=0)  # W_inh
    w_inh_last: float = param(-3.0, le=0)  # W_inh on the last layer-2 neuron
    w_lateral: float = param(-1.0, le=0)  # layer-2 mutual inhibition
    input_scale: float = param(100.0, gt=0)  # mV/ms per unit gain
    layer1_offset: float = 0.25  # mV/ms
    weight_unit: float = param(1.0, gt=0)  # mV/ms per unit weight
    tau_syn_ms: float = param(100.0, gt=0)  # ms
    tau_in_ms: float = param(1.0, gt=0)  # ms
    t1_ms: float = param(2.0, ge=0)  # ms
    t2_ms: float = param(4.0, ge=0)  # ms
    window_ms: float = param(50.0, gt=0)  # ms
    dt_ms: float = param(0.1, gt=0)  # ms
    neuron: IzhikevichParams = field(default=class_2)

    def _check(self) -> None:
        # Bounds before work: refused with what one estimate would simulate.
        if self.n > MAX_N:
            raise ParamError(
                f"ParallaxParams.n must be at most {MAX_N:,}, got {self.n!r}: one estimate "
                f"would simulate {2 * self.n:,} neurons and {5 * self.n - 4:,} synapses"
            )
        steps = self.window_ms / self.dt_ms
        if steps > MAX_STEPS:
            raise ParamError(
                f"ParallaxParams.window_ms must be at most {MAX_STEPS:,} time steps of dt_ms, "
                f"got window_ms={self.window_ms!r}, dt_ms={self.dt_ms!r}: {steps:,.0f} steps "
                "per estimate"
            )
        if not self.t1_ms <= self.t2_ms < self.window_ms:
            raise self.fail(
                "needs 0 <= t1_ms <= t2_ms < window_ms, got "
                f"t1_ms={self.t1_ms!r}, t2_ms={self.t2_ms!r}, window_ms={self.window_ms!r}"
            )
        if self.dt_ms > self.tau_in_ms:
            raise self.fail(
                f"needs dt_ms <= tau_in_ms, got dt_ms={self.dt_ms!r}, tau_in_ms={self.tau_in_ms!r}"
            )

    @property
    def gains(self) -> np.ndarray:
        """G_i for i = 1..N (Eq. 2), shape (N,)."""
        return self.gain_offset + self.gain_step * np.arange(self.n)

    @property
    def k_min(self) -> float:
        """Smallest resolvable k, G_1."""
        return float(self.gain_offset)

    @property
    def k_max(self) -> float:
        """Largest resolvable k, G_N."""
        return float(self.gains[-1])

    def decode(self, winner: np.ndarray | int | None) -> np.ndarray | float:
        """k from a 0-based layer-2 winner index (-1 or None: no winner).

        Winner index w (0-based) means G[w-1] < k < G[w], decoded as the midpoint
        G[w] - step/2; w = 0 (k < G[0]) and no winner (k > G[N-1]) give NaN.
        """
        if winner is None:
            return math.nan
        w = np.asarray(winner)
        g = self.gains
        out = np.where(w >= 1, g[np.clip(w, 0, self.n - 1)] - self.gain_step / 2, np.nan)
        return float(out) if out.ndim == 0 else out


def connectivity(params: ParallaxParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Layer-1 -> layer-2 synapses of one network: (pre, post, weight), 0-based."""
    n = params.n
    j = np.arange(n)
    pre = [j, j[1:] - 1, j[:-1] + 1]
    post = [j, j[1:], j[:-1]]
    w = [np.full(n, params.w_exc), np.full(n - 1, params.w_inh), np.full(n - 1, params.w_inh)]
    pre, post, w = np.concatenate(pre), np.concatenate(post), np.concatenate(w)
    # The last layer-2 neuron has no neighbour N+1; its inhibition from N-1 is -3.
    w[(pre == n - 2) & (post == n - 1)] = params.w_inh_last
    return pre, post, w


@dataclass(frozen=True)
class ParallaxEstimate:
    """One distance estimate.

    Attributes
    ----------
    alpha, beta : float, rad
        The inputs.
    k : float
        Decoded D/E, NaN when out of range.
    k_eq1 : float
        Eq. 1's exact value, for comparison.
    winner : int
        0-based index of the winning layer-2 neuron (the first to fire), -1 if none fired
        (as in :class:`ParallaxBatch`).
    in_range : bool
        Whether k was resolved (G[0] < k < G[N-1]).
    n_winners : int
        Number of distinct layer-2 neurons that fired (1 for a clean winner-takes-all).
    layer1_spikes, layer2_spikes : tuple of ndarray
        (neuron indices, spike times in ms) of each layer.
    readout : dict
        What the readout circuit reported for this estimate (empty without one).
    """

    alpha: float
    beta: float
    k: float
    k_eq1: float
    winner: int
    in_range: bool
    n_winners: int
    layer1_spikes: tuple[np.ndarray, np.ndarray]
    layer2_spikes: tuple[np.ndarray, np.ndarray]
    readout: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ParallaxBatch:
    """Many estimates from one network run; arrays of shape (n,).

    Attributes
    ----------
    k : ndarray of float
        Decoded D/E, NaN where out of range.
    winner : ndarray of int
        0-based winner index, -1 where no layer-2 neuron fired.
    n_winners : ndarray of int
        Distinct layer-2 neurons that fired.
    winner_time_ms : ndarray of float, ms
        Time of the winner's first spike, NaN where none.
    readout : dict of ndarray
        The readout circuit's per-estimate arrays (empty without one).
    """

    k: np.ndarray
    winner: np.ndarray
    n_winners: np.ndarray
    winner_time_ms: np.ndarray
    readout: dict = field(default_factory=dict)

    @property
    def in_range(self) -> np.ndarray:
        """Whether each k was resolved."""
        return np.isfinite(self.k)


def _angle_array(name: str, values) -> np.ndarray:
    if isinstance(values, str | bytes | dict) or (
        not hasattr(values, "__len__") and not np.isscalar(values)
    ):
        raise ValueError(
            f"{name} must be an array_like of angles in rad, got {type(values).__name__} {values!r}"
        )
    # As estimate() refuses them: Brian2 quantities (np.asarray would read 40 mV as
    # 0.04 rad) and masked arrays (np.asarray would drop the mask), whole or as elements.
    items = values if isinstance(values, list | tuple) else ()
    for value in (values, *items):
        problem = angle_type_problem(name, value)
        if problem is not None:
            raise ValueError(problem)
    try:
        x = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array_like of angles in rad: {exc}") from None
    if x.dtype == bool or not (
        np.issubdtype(x.dtype, np.integer) or np.issubdtype(x.dtype, np.floating)
    ):
        raise ValueError(f"{name} must hold real numbers (rad), got an array of {x.dtype}")
    if x.ndim > 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {x.shape}")
    return np.atleast_1d(x.astype(float))


def validate_angle_arrays(
    alphas: Sequence[float], betas: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Check arrays of parallax angles; ValueError names the first bad element.

    ``alphas`` and ``betas`` are array_like of real numbers in rad, one-dimensional, of one
    length; returned as float arrays. Booleans, complex numbers, strings, dicts,
    generators, arrays of other shapes, Brian2 quantities and masked arrays are refused
    (as :func:`~cx_bodysize.geometry.validate_angles` refuses them for one pair).
    """
    a = _angle_array("alphas", alphas)
    b = _angle_array("betas", betas)
    if a.shape != b.shape:
        raise ValueError(f"alphas and betas must have one length, got {a.size} and {b.size}")
    if a.size == 0:
        raise ValueError("alphas and betas are empty")
    bad = ~(
        np.isfinite(a) & np.isfinite(b) & (a > 0) & (a < np.pi) & (b > 0) & (b < np.pi) & (b > a)
    )
    if bad.any():
        i = int(np.argmax(bad))
        try:
            validate_angles(a[i], b[i])
        except ValueError as exc:
            raise ValueError(f"element {i}: {exc}") from None
    return a, b


def afferent_gains(
    gains: np.ndarray, alphas: np.ndarray, betas: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Layer 1's input gains for a batch: sin(alpha) and G_i sin(beta - alpha), shape (batch*N,)."""
    return (
        np.repeat(np.sin(alphas), len(gains)),
        (np.sin(betas - alphas)[:, None] * gains[None, :]).ravel(),
    )


class _Objects:
    """The Brian2 objects of one PB network for ``batch`` estimates, on any Brian2 device.

    Built the same way for the runtime (``codeobj_class`` given) and for Brian2's
    ``cpp_standalone`` device (``codeobj_class=None``, in :mod:`cx_bodysize.standalone`).
    """

    def __init__(self, params: ParallaxParams, batch: int, cls: type | None, readout=None) -> None:
        p, n = params, params.n
        ms, mV = b2.ms, b2.mV
        # One clock with a fixed name: Brian2's generated code names the clock, so fixed
        # names let every network of this shape reuse the compiled code from the cache.
        self.clock = clock = b2.Clock(p.dt_ms * ms, name="pb_clock")
        self.batch = batch
        namespace = {
            "t1": p.t1_ms * ms,
            "t2": p.t2_ms * ms,
            "tau_in": p.tau_in_ms * ms,
            "input_scale": p.input_scale * mV / ms,
            "tau_syn": p.tau_syn_ms * ms,
            "weight_unit": p.weight_unit * mV / ms,
        }
        # Visual afferents: inhibition from t1 with gain sin(alpha), excitation from t2
        # with gain G_i sin(beta - alpha); each current rises with time constant tau_in.
        l1_eqs = """
        I_vis = input_scale*(g_exc*on_exc - g_inh*on_inh) : volt/second
        on_inh = int(t >= t1)*(1 - exp(-(t - t1)/tau_in)) : 1 (shared)
        on_exc = int(t >= t2)*(1 - exp(-(t - t2)/tau_in)) : 1 (shared)
        g_inh : 1
        g_exc : 1
        """
        # Layer 1 fires at most once per decision: it reports a binary code, above or
        # below the boundary, which layer 2 compares between neighbours. All neurons of a
        # layer are one type, so their parameters are shared (one value per group).
        self.l1 = make_izhikevich_group(
            n * batch,
            p.neuron,
            extra_equations=l1_eqs,
            extra_current="+ I_vis",
            clock=clock,
            codeobj_class=cls,
            name="pb_layer1",
            shared_params=True,
            once=True,
        )
        self.l1.namespace.update(namespace)
        self.l1.I_bias = (p.neuron.bias + p.layer1_offset) * mV / ms
        l2_eqs = "dI_syn/dt = -I_syn/tau_syn : volt/second\n"
        self.l2 = make_izhikevich_group(
            n * batch,
            p.neuron,
            extra_equations=l2_eqs,
            extra_current="+ I_syn",
            clock=clock,
            codeobj_class=cls,
            name="pb_layer2",
            shared_params=True,
        )
        self.l2.namespace.update(namespace)
        offsets = (np.arange(batch) * n)[:, None]

        def synapses(source, name, pre, post, w):
            # One estimate's synapses (pre -> post, 0-based), repeated for each of the batch.
            syn = b2.Synapses(
                source,
                self.l2,
                model="w : 1",
                on_pre="I_syn_post += w*weight_unit",
                clock=clock,
                codeobj_class=cls,
                namespace=namespace,
                name=name,
            )
            syn.connect(i=(offsets + pre).ravel(), j=(offsets + post).ravel())
            syn.w = w
            return syn

        pre, post, w = connectivity(p)
        self.s12 = synapses(self.l1, "pb_l1_l2", pre, post, np.tile(w, batch))
        j = np.arange(n - 1)
        lateral = (np.concatenate([j, j + 1]), np.concatenate([j + 1, j]))
        self.s22 = synapses(self.l2, "pb_l2_l2", *lateral, p.w_lateral)
        self.m2 = b2.SpikeMonitor(self.l2, codeobj_class=cls, name="pb_spikes2")
        self.net = b2.Network(self.l1, self.l2, self.s12, self.s22, self.m2, name="pb_network")
        # Layer 1's spikes are reported by single estimates (for rasters); batches need
        # only the layer-2 winners, and recording some 45 spikes per estimate would cost.
        self.m1 = None
        if batch == 1:
            self.m1 = b2.SpikeMonitor(self.l1, codeobj_class=cls, name="pb_spikes1")
            self.net.add(self.m1)
        self.readout = readout
        self.readout_state = None
        if readout is not None:
            self.readout_state = readout.build(p, self.l2, clock, cls, batch)
            self.net.add(*self.readout_state.objects)
        self.duration = p.window_ms * ms
        self.gains = p.gains


#: The PB network's builder, for :func:`cx_bodysize.engine.runner`.
BUILDER = "cx_bodysize.pb:build_network"


def _readout_from_spec(spec):
    """A readout from its spec (``{"factory": "pkg.module:Class", "params": {...}}``), or the
    readout object itself (runtime only)."""
    if spec is None or not isinstance(spec, Mapping):
        return spec
    module, name = spec["factory"].split(":")
    cls = getattr(importlib.import_module(module), name)  # a registry by name, not an import
    return cls.from_spec(spec)


def build_network(spec: Mapping, codeobj_class: type | None) -> Built:
    """Builder of the PB network (and its readout) for the engine.

    Parameters
    ----------
    spec : mapping
        ``params`` (a :class:`ParallaxParams` as a dict, or the object), ``batch`` (copies
        of the network, one per estimate) and ``readout`` (None, a readout's spec from its
        ``to_spec()``, or, on the runtime only, the readout object).
    codeobj_class : type or None
        Brian2 code-object class (None: the device's default).

    Returns
    -------
    Built
        Inputs ``g_inh`` and ``g_exc`` (layer 1's afferent gains, sin(alpha) and
        G_i sin(beta - alpha), one per neuron and estimate) and the readout's; monitors
        ``pb_spikes2`` (layer 2), ``pb_spikes1`` (layer 1, single estimates only) and
        ``readout``; a single estimate with a readout may stop at the readout's first spike
        (unless the readout's ``stops_at_first_spike`` is False).
    """
    raw = spec["params"]
    params = raw if isinstance(raw, ParallaxParams) else from_dict(ParallaxParams, raw)
    batch = int(spec["batch"])
    readout = _readout_from_spec(spec.get("readout"))
    o = _Objects(params, batch, codeobj_class, readout)
    inputs = {"g_inh": (o.l1, "g_inh"), "g_exc": (o.l1, "g_exc")}
    monitors = {"pb_spikes2": o.m2}
    if o.m1 is not None:
        monitors["pb_spikes1"] = o.m1
    stop_on = None
    if readout is not None:
        group = o.readout_state.group
        inputs.update({name: (group, name) for name in readout.input_variables})
        monitors["readout"] = o.readout_state.monitor
        # A readout may decline the early stop (several output neurons: the first spike of
        # one would cut the others' decisions short).
        stops = getattr(readout, "stops_at_first_spike", True)
        stop_on = "readout" if batch == 1 and stops else None
    objects = {"layer1": o.l1, "layer2": o.l2, "l1_l2": o.s12, "l2_l2": o.s22, "clock": o.clock}
    if readout is not None:
        objects["readout"] = o.readout_state.group
    return Built(o.net, o.duration, inputs, monitors, stop_on, objects)


def _first_spikes(indices: np.ndarray, times_ms: np.ndarray, n: int, batch: int):
    """Per estimate: the first layer-2 spike's local index and time, and distinct firers."""
    winner = np.full(batch, -1, dtype=int)
    t_win = np.full(batch, np.nan)
    n_win = np.zeros(batch, dtype=int)
    if indices.size:
        block, local = np.divmod(indices, n)
        order = np.lexsort((local, times_ms, block))  # by block, then time, then index
        block_s = block[order]
        first = np.ones(order.size, dtype=bool)
        first[1:] = block_s[1:] != block_s[:-1]
        winner[block_s[first]] = local[order][first]
        t_win[block_s[first]] = times_ms[order][first]
        pairs = np.unique(indices)
        n_win[:] = np.bincount(pairs // n, minlength=batch)
    return winner, t_win, n_win


class ParallaxNetwork:
    """The PB parallax distance network (Eq. 1, 2) as a Brian2 network.

    Parameters
    ----------
    params : ParallaxParams
        Network parameters; the defaults are the paper's (N = 90, G_i = 0.05 (i-1) + 1).
    engine : {"auto", "standalone", "runtime", "numpy", "cython"}, optional
        How Brian2 runs it (:mod:`cx_bodysize.engine`). ``"standalone"`` compiles the
        network once per batch size (:data:`cx_bodysize.engine.batching.SIZES`) into a cache
        shared by all processes; the runtime engines build it once per batch size in this
        process and reset it with ``store()``/``restore()``.
    max_chunk : int
        Largest number of estimates in one run of the runtime engines (the standalone
        engine runs chunks of the sizes it has built).
    readout : object, optional
        A circuit driven by layer 2 and simulated in the same run, such as the decision
        neuron of :mod:`cx_bodysize.output`. It provides ``build(params, layer2, clock,
        codeobj_class, batch)`` returning a state with ``objects``, ``group`` and
        ``monitor`` (a SpikeMonitor of ``group``), ``input_variables`` (the names of
        ``group``'s per-run variables), ``inputs(**inputs)`` giving their values (in SI
        base units), and ``collect_spikes(i, t_ms, batch) -> dict`` of per-estimate arrays.
        A readout with ``to_spec()`` (and the class method ``from_spec``) can be compiled;
        another runs on the runtime. One that also gives ``size`` (its neurons per
        estimate, copy ``b``'s numbered ``b * size ...``) lets a new machine's first
        batches run as single estimates while their chunk sizes build.
    stop_early : bool
        The default of :meth:`estimate`'s ``stop_early``: with a readout, end a run in the
        time step in which the readout first fires (True, the default, as in
        :class:`~cx_bodysize.model.BodySizeModel`) or record the whole window (False, for a
        raster). Without a readout it changes nothing.

    Notes
    -----
    Brian2's global preferences, device and clock are never changed: compiled builds
    happen in a child process.

    Examples
    --------
    >>> import numpy as np
    >>> net = ParallaxNetwork()
    >>> est = net.estimate(np.radians(40), np.radians(52))
    >>> round(est.k, 2), round(est.k_eq1, 2)  # doctest: +SKIP
    (3.08, 3.09)
    """

    _CACHE_SIZE = 4

    def __init__(
        self,
        params: ParallaxParams | None = None,
        *,
        engine: str | None = None,
        max_chunk: int = 2000,
        readout=None,
        stop_early: bool = True,
    ) -> None:
        self.params = ParallaxParams() if params is None else params
        if not isinstance(self.params, ParallaxParams):
            raise ValueError(f"params must be ParallaxParams, got {params!r}")
        if isinstance(max_chunk, bool) or not isinstance(max_chunk, int) or max_chunk < 1:
            raise ValueError(f"max_chunk must be a positive integer, got max_chunk={max_chunk!r}")
        if not isinstance(stop_early, bool):
            raise ValueError(f"stop_early must be True or False, got stop_early={stop_early!r}")
        self.engine = _engine.resolve_engine(engine)
        self.readout = readout
        self._readout_spec = readout
        if readout is not None and hasattr(readout, "to_spec"):
            self._readout_spec = readout.to_spec()
        if not _engine.get_engine(self.engine).runs(self._spec(1)):
            _log.info("no compiled form of readout %r: the PB network runs on the runtime", readout)
            self.engine = _engine.runtime_engine("runtime")
        self.max_chunk = max_chunk
        self.stop_early = stop_early
        self._runners: OrderedDict[int, object] = OrderedDict()
        self._owner = _building_owner(sys._getframe(1))
        #: The single-estimate runner whose objects brian_objects() handed out: kept for
        #: good (never dropped from the cache with the user's edits in it).
        self._objects_runner = None

    def __repr__(self) -> str:
        p = self.params
        return f"ParallaxNetwork(N={p.n}, k in [{p.k_min:g}, {p.k_max:g}], engine={self.engine!r})"

    def _spec(self, batch: int) -> dict:
        return {"params": to_dict(self.params), "batch": int(batch), "readout": self._readout_spec}

    def _network(self, batch: int):
        if batch == 1 and self._objects_runner is not None:
            return self._objects_runner  # the one whose objects the user holds
        runner = self._runners.get(batch)
        if runner is None:
            runner = _engine.runner(BUILDER, self._spec(batch), self.engine)
            self._runners[batch] = runner
            while len(self._runners) > self._CACHE_SIZE:
                self._runners.popitem(last=False)
        else:
            self._runners.move_to_end(batch)
        return runner

    def brian_objects(self) -> dict:
        """The Brian2 objects of a single-estimate network on the runtime, by name.

        ``network`` (the ``brian2.Network``), ``layer1``, ``layer2``, ``l1_l2``, ``l2_l2``,
        ``clock`` and, with a readout, ``readout``: to attach a ``StateMonitor`` (add it to
        ``network``) before the next :meth:`estimate`, or to change a parameter, a state
        variable's initial value or a synaptic weight, which the next :meth:`estimate` and
        every later one then use (``docs/change_the_model.md``); once they are changed,
        :meth:`run_batch` and :meth:`estimate_batch` run their cases one at a time on these
        objects, so that they use the changes too. Only the runtime engines have them;
        :meth:`runtime_twin` gives this network on one.

        Raises
        ------
        ValueError
            On the compiled engine (its objects live in a binary), saying how to get the
            runtime twin.
        cx_bodysize.engine.runtime.UnkeptEditError
            From a later estimate, for a change the runtime's reset cannot keep (synapses
            added or removed, the clock's dt), saying what to do instead.
        """
        if not _engine.get_engine(self.engine).keeps_objects:
            raise ValueError(self._no_objects_message())
        runner = self._network(1)
        built = getattr(runner, "built", None)
        if built is None:
            raise ValueError(self._no_objects_message())
        track = getattr(runner, "track_edits", None)  # an engine of register_engine may have none
        if track is not None:
            track()
        self._objects_runner = runner
        return {"network": built.network, **built.objects}

    def _no_objects_message(self) -> str:
        if self._owner is None:
            called, net = "ParallaxNetwork.brian_objects()", "net"
            rebuild = "ParallaxNetwork(params, engine='runtime', readout=...)"
        else:
            called, net = f"{self._owner}.network.brian_objects()", f"{self._owner}.network"
            rebuild = f"a {self._owner}(..., engine='runtime')"
        return (
            f"{called}: the {self.engine} engine keeps no Brian2 objects in this process (its "
            f"network is a built binary); {net}.runtime_twin() is this network (its "
            "parameters and readout) on the runtime engine, where brian_objects() works and "
            "every estimate decides the same; the network keeps no state between estimates "
            f"(V_th and the readout's other inputs are given to each). Or build {rebuild}"
        )

    def runtime_twin(self) -> ParallaxNetwork:
        """This network on the runtime engine, with Brian2 objects (:meth:`brian_objects`).

        The same parameters, readout, ``max_chunk`` and ``stop_early``: every estimate
        decides the same as on this network's engine (``tests/test_engines.py``). The
        network itself keeps no state from one estimate to the next (each starts from the
        initial state; V_th and the readout's other inputs come with each run), so nothing
        else is to copy. The twin is built anew: edits made to another twin's objects are
        not in it.
        """
        return ParallaxNetwork(
            self.params,
            engine="runtime",
            max_chunk=self.max_chunk,
            readout=self.readout,
            stop_early=self.stop_early,
        )

    def _inputs(
        self, alphas: np.ndarray, betas: np.ndarray, readout_inputs: dict, batch: int
    ) -> dict:
        if alphas is None:  # no visual input: the afferents are silent
            g_inh = g_exc = np.zeros(batch * self.params.n)
        else:
            g_inh, g_exc = afferent_gains(self.params.gains, alphas, betas)
        values = {"g_inh": g_inh, "g_exc": g_exc}
        if self.readout is not None:
            values.update(self.readout.inputs(batch=batch, **readout_inputs))
        return values

    def _collect(self, spikes: dict, batch: int) -> dict:
        if self.readout is None:
            return {}
        i, t = spikes["readout"]
        return self.readout.collect_spikes(i, t, batch)

    def _check_readout_inputs(self, readout_inputs: dict) -> None:
        if self.readout is None:
            if readout_inputs:
                raise ValueError(
                    f"this network has no readout, so it takes no {', '.join(sorted(readout_inputs))}; "
                    "give ParallaxNetwork a readout (e.g. DecisionNeuron()) or use BodySizeModel"
                )
            return
        self.readout.inputs(**readout_inputs)  # bad inputs fail before anything is built

    def estimate(
        self, alpha: float, beta: float, *, stop_early: bool | None = None, **readout_inputs
    ) -> ParallaxEstimate:
        """Estimate k = D/E from one pair of angles.

        Parameters
        ----------
        alpha : float, rad, in (0, pi)
            Angle at t1 from the displacement direction.
        beta : float, rad
            Angle at t2 from the displacement direction; in (alpha, pi).
        stop_early : bool, optional
            With a readout: end the run in the time step in which the readout neuron first
            fires, instead of at the end of the window. What the readout decides is final
            then, but every spike train stops there. Default: the network's ``stop_early``.
        **readout_inputs
            Per-run inputs of the readout circuit, if any (scalars).

        Returns
        -------
        ParallaxEstimate
            The decoded k (NaN when out of range), the winner and both layers' spikes.
        """
        a, b = validate_angles(alpha, beta)
        stop = self.stop_early if stop_early is None else stop_early
        if not isinstance(stop, bool | np.bool_):
            raise ValueError(f"stop_early must be True or False, got stop_early={stop_early!r}")
        if self.readout is None:
            self._check_readout_inputs(readout_inputs)
        # The readout checks its inputs here, before anything is built.
        inputs = self._inputs(np.array([a]), np.array([b]), readout_inputs, 1)
        runner = self._network(1)
        spikes = runner.run(inputs, stop_early=bool(stop) and self.readout is not None)
        n = self.params.n
        i2, t2 = spikes["pb_spikes2"]
        winner, _, n_win = _first_spikes(i2, t2, n, 1)
        w = int(winner[0])  # -1: no winner
        k = self.params.decode(w)
        return ParallaxEstimate(
            alpha=a,
            beta=b,
            k=float(k),
            k_eq1=parallax_ratio(a, b),
            winner=w,
            in_range=bool(np.isfinite(k)),
            n_winners=int(n_win[0]),
            layer1_spikes=spikes["pb_spikes1"],
            layer2_spikes=(i2, t2),
            readout=self._collect(spikes, 1),
        )

    def _scheduler(self) -> BatchScheduler:
        """The batch scheduler of this network on its engine (`cx_bodysize.engine.scheduler`)."""
        widths = None
        if self.readout is None:
            widths = {"pb_spikes2": self.params.n}
        elif isinstance(getattr(self.readout, "size", None), int):
            widths = {"pb_spikes2": self.params.n, "readout": int(self.readout.size)}
        return BatchScheduler(
            BUILDER, self.engine, self._spec, self._network, max_chunk=self.max_chunk, widths=widths
        )

    def run_batch(
        self, alphas: Sequence[float], betas: Sequence[float], **readout_inputs
    ) -> ParallaxBatch:
        """Evaluate many estimates, each in its own copy of the network, in few runs.

        The estimates are split into chunks; each chunk is one run of a network holding a
        copy of both layers per estimate (the runtime: equal chunks of at most
        ``max_chunk``; standalone: chunks of its built sizes, two at a time on two cores).
        The last chunk is padded with copies of its first estimate.

        Parameters
        ----------
        alphas, betas : array_like of float, rad, shape (n,)
            Angle pairs, each valid as for :meth:`estimate`.
        **readout_inputs
            Per-estimate inputs of the readout circuit: scalars or arrays of shape (n,)
            (the readout says which; see its ``inputs``).
        """
        a, b = validate_angle_arrays(alphas, betas)
        return self._run_cases(a, b, a.size, readout_inputs)

    def run_dark(self, n: int, **readout_inputs) -> ParallaxBatch:
        """``n`` runs with no visual input at all (both afferents silent): what the network
        and its readout do in the dark, as a dark-reared fly's development has it.

        ``n`` is an int >= 1; readout inputs as for :meth:`run_batch`. Layer 1 then stays
        at rest, no layer-2 neuron wins (k is NaN), and the readout gets no drive.
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got n={n!r}")
        return self._run_cases(None, None, int(n), readout_inputs)

    def _run_cases(self, a, b, total: int, readout_inputs: dict) -> ParallaxBatch:
        self._check_readout_inputs(readout_inputs)
        per_case = (
            {} if self.readout is None else self.readout.per_case_inputs(total, **readout_inputs)
        )
        n = self.params.n

        def inputs(lo: int, hi: int, size: int) -> dict:
            pad = size - (hi - lo)

            def chunk(x):
                if x is None:
                    return None
                return np.concatenate([x[lo:hi], np.repeat(x[lo : lo + 1], pad, axis=0)])

            return self._inputs(
                chunk(a), chunk(b), {k: chunk(v) for k, v in per_case.items()}, size
            )

        def read(spikes: dict, size: int, count: int):
            w, t, m = _first_spikes(*spikes["pb_spikes2"], n, size)
            out = {key: np.asarray(v)[:count] for key, v in self._collect(spikes, size).items()}
            return w[:count], t[:count], m[:count], out

        results = self._scheduler().run(total, inputs, read, edited=self._edited_single())
        collected: dict[str, list] = {}
        for r in results:
            for key, v in r[3].items():
                collected.setdefault(key, []).append(v)
        winner = np.concatenate([r[0] for r in results])
        return ParallaxBatch(
            k=np.asarray(self.params.decode(winner), dtype=float),
            winner=winner,
            n_winners=np.concatenate([r[2] for r in results]),
            winner_time_ms=np.concatenate([r[1] for r in results]),
            readout={key: np.concatenate(v) for key, v in collected.items()},
        )

    def _edited_single(self):
        """The single-estimate runner if the user changed its Brian2 objects (see
        :meth:`brian_objects`), else None. A batch then runs its cases one by one on it,
        with the changes (the networks of other sizes are built from the parameters alone,
        and would silently leave them out); slower, and the same spikes as a chunk run."""
        edited = getattr(self._objects_runner, "edited", None)
        if edited is None or not edited():
            return None
        runner = self._objects_runner
        if self.readout is not None and not isinstance(getattr(self.readout, "size", None), int):
            raise ValueError(
                "the Brian2 objects of this network were changed, so a batch runs its cases "
                f"one at a time on them, which needs a readout with a size; {self.readout!r} "
                "has none: call estimate() for each case, or change the parameter objects"
            )
        return runner

    def estimate_batch(self, alphas: Sequence[float], betas: Sequence[float]) -> np.ndarray:
        """Decoded k for many angle pairs (NaN where out of range), shape (n,).

        ``alphas`` and ``betas`` are array_like of float in rad, shape (n,).

        See :meth:`run_batch` for the winners and their timing.
        """
        return self.run_batch(alphas, betas).k


def _building_owner(frame) -> str | None:
    """The class of the cx_bodysize object whose method builds a ParallaxNetwork (a
    BodySizeModel's ``network``), so that messages name what the user called; None when
    a user's code builds it. ``frame`` is the frame that called ``ParallaxNetwork()``.
    """
    owner = frame.f_locals.get("self") if frame is not None else None
    if owner is None or isinstance(owner, ParallaxNetwork):
        return None
    cls = type(owner)
    return cls.__name__ if cls.__module__.startswith("cx_bodysize.") else None
