"""The decision (output) neuron: fire means "reachable, try to catch" (Section III).

One Izhikevich class-2 neuron per estimate, driven by the PB layer-2 winner and by the
threshold current of the paper, I_A = -g_A V_th::

    dv/dt = 0.04 v^2 + 5 v + 140 - u + I_bias + I_D + I_A
    I_A   = -g_A V_th
    I_D   = drive_offset + g_D (N - 1 - w) / (N - 1)     once layer-2 neuron w has fired

Why the drive falls with the index. The paper says the output neuron "will receive an
input current proportional to the index of the firing neurons", yet the neuron must fire
for *near* objects (small k, small index w) and raising V_th (hyperpolarising it) must
shrink the set of distances it fires for. A drive growing with w would make the neuron fire
for far objects first. So the winner's synapse carries a current proportional to the
winner's index counted from the far end of the array, N - 1 - w: equivalently, a constant
excitation from any winner minus a part proportional to the index itself. The neuron then
fires exactly for the winners with ``drive_offset + g_D (N-1-w)/(N-1) - g_A V_th`` above its
threshold, a set of near distances that shrinks as V_th grows. ``docs/model.md`` has more.

With V_th = 0 (the paper's initial value) the farthest winner still gets
``drive_offset`` = 1 mV/ms over the class-2 bias, above the neuron's step threshold
(about 0.74 mV/ms over the bias), so the untrained neuron fires for every distance.

Why class 2. The paper names class II for the PB's two layers and no type for this neuron;
we use the same (our reading). Its mechanism matters here in two ways (``cx_bodysize.neurons``
has the measurements): it fires within a bounded latency once its input passes threshold,
so the decision is made inside the window rather than by the window's length; and it
shows post-inhibitory facilitation: I_A hyperpolarises it from the start of the window, its recovery variable falls,
and the winner's drive then fires it on a rebound at a net current below its step
threshold from rest. So V_th sets the boundary through the neuron's dynamics, not as a
plain current threshold, and the V_th-to-boundary relation is measured
(``benchmarks/vth_boundary.py``, ``docs/model.md``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import brian2 as b2
import numpy as np

from cx_bodysize.neurons import IzhikevichParams, class_2, make_izhikevich_group
from cx_bodysize.plasticity import V_TH_BOUND_MV
from cx_bodysize.validation import ParamError, ParamTypeError, Validated, from_dict, param, to_dict

__all__ = [
    "NAME_MAX_CHARS",
    "NAMES_MAX",
    "DecisionParams",
    "DecisionNeuron",
    "OutputNeurons",
    "check_names",
]

#: The largest drive (g_D, drive_offset, mV/ms) and threshold gain (g_A, 1/ms) accepted:
#: the Izhikevich neuron's input is a few mV/ms (its step threshold about 0.74 over the
#: bias), so larger values mean nothing and huge ones overflow the drive to inf.
DRIVE_BOUND = 1000.0
G_A_BOUND = 100.0
#: Output-neuron names: Python identifiers of at most this many characters ...
NAME_MAX_CHARS = 64
#: ... and at most this many neurons on one PB (each adds a neuron per estimate).
NAMES_MAX = 1000

_DRIVE_CODE = "I_D_post = clip(w_drive, I_D_post, inf*mV/ms)"


def _driven(layer2, group, pre, post, w_drive, name: str, clock, codeobj_class) -> _State:
    """``group`` driven from ``layer2`` (synapse ``pre`` -> neuron ``post``, each latching
    its ``w_drive``; Brian2 objects ``pb_to_NAME`` and ``NAME_spikes``), with its monitor."""
    syn = b2.Synapses(
        layer2,
        group,
        model="w_drive : volt/second",
        on_pre=_DRIVE_CODE,
        clock=clock,
        codeobj_class=codeobj_class,
        name=f"pb_to_{name}",
    )
    syn.connect(i=pre, j=post)
    syn.w_drive = w_drive
    mon = b2.SpikeMonitor(group, codeobj_class=codeobj_class, name=f"{name}_spikes")
    return _State([group, syn, mon], group, mon)


def _real_array(name: str, value) -> np.ndarray:
    """``value`` as a float array; ValueError for non-real or non-finite values, or values
    past +-``V_TH_BOUND_MV``; TypeError for a masked array (its mask would be lost)."""
    if isinstance(value, np.ma.MaskedArray):
        raise ParamTypeError(
            f"{name} must be real and finite (mV), got a masked array {name}={value!r}"
        )
    try:
        v = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be real and finite (mV), got {name}={value!r}: {exc}"
        ) from None
    if v.dtype == bool or not (
        np.issubdtype(v.dtype, np.integer) or np.issubdtype(v.dtype, np.floating)
    ):
        raise ValueError(f"{name} must be real and finite (mV), got {name}={value!r}")
    v = v.astype(float)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite (mV), got {name}={value!r}")
    if v.size and np.abs(v).max() > V_TH_BOUND_MV:
        raise ValueError(f"{name} must be within +-{V_TH_BOUND_MV:g} mV, got {name}={value!r}")
    return v


class _MaxIsOrderFree(logging.Filter):
    """Drop Brian2's order-of-execution warning for the drive synapse only.

    The drive is the maximum of the arriving weights, which does not depend on the order in
    which simultaneous spikes are applied; Brian2 cannot see that and warns.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return "I_D_post = clip(w_drive, I_D_post" not in record.getMessage()


logging.getLogger("brian2.codegen.generators.base").addFilter(_MaxIsOrderFree())


@dataclass(frozen=True)
class DecisionParams(Validated):
    """Parameters of the decision neuron.

    Attributes
    ----------
    g_A : float, 1/ms, in (0, 100]
        Gain of the threshold current, I_A = -g_A V_th (paper: g_A = 1).
    g_D : float, mV/ms, in (0, 1000]
        Span of the winner's drive over the array: the most preferred winner (see
        ``prefers``) gets ``g_D`` more than the least.
    drive_offset : float, mV/ms, in (0, 1000]
        Drive from the least preferred winner (``"near"``: the farthest, w = N - 1;
        ``"far"``: the nearest, w = 0).
    neuron : IzhikevichParams
        The neuron type (class 2, as the PB layers).
    prefers : {"near", "far"}
        Which winners drive the neuron most. ``"near"`` (the catch's, the default): the
        drive falls with the index, ``drive_offset + g_D (N-1-w)/(N-1)``, so the neuron
        fires for near targets and raising V_th shrinks that set to nearer ones. ``"far"``:
        the drive grows with the index, ``drive_offset + g_D w/(N-1)``, the paper's wording
        ("an input current proportional to the index of the firing neurons"), so the
        neuron fires for far targets (large k, e.g. a high lintel) and raising V_th leaves
        only farther ones.
    """

    g_A: float = param(1.0, gt=0, le=G_A_BOUND)  # 1/ms, the paper's g_A
    g_D: float = param(4.0, gt=0, le=DRIVE_BOUND)  # mV/ms
    drive_offset: float = param(1.0, gt=0, le=DRIVE_BOUND)  # mV/ms
    neuron: IzhikevichParams = field(default=class_2)
    prefers: str = param("near", choices=("near", "far"))

    def drive(self, winner: np.ndarray | int, n: int) -> np.ndarray:
        """I_D in mV/ms for 0-based winner indices of an N-neuron layer 2."""
        w = np.asarray(winner, dtype=float)
        if self.prefers == "far":
            return self.drive_offset + self.g_D * w / (n - 1)
        return self.drive_offset + self.g_D * (n - 1 - w) / (n - 1)


@dataclass
class _State:
    objects: list
    group: b2.NeuronGroup
    monitor: b2.SpikeMonitor


class DecisionNeuron:
    """A readout for :class:`~cx_bodysize.pb.ParallaxNetwork`: one decision neuron per estimate.

    Its per-run input is ``v_th`` (mV), scalar or one value per estimate (:meth:`inputs`).
    It reports ``fired`` (bool), ``n_spikes`` and ``first_spike_ms`` per estimate, and for
    small batches (under 64) each estimate's spike times in ms (``spike_times_ms``, else
    None). It has a spec (:meth:`to_spec`), so the compiled engine builds it.
    """

    #: The decision group's per-run variables.
    input_variables = ("V_th",)
    #: Neurons per estimate (one).
    size = 1

    def __init__(self, params: DecisionParams | None = None) -> None:
        self.params = DecisionParams() if params is None else params
        if not isinstance(self.params, DecisionParams):
            raise ValueError(f"params must be DecisionParams, got {params!r}")

    def __repr__(self) -> str:
        return f"DecisionNeuron({self.params!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, DecisionNeuron) and other.params == self.params

    def __hash__(self) -> int:
        return hash(self.params)

    def to_spec(self) -> dict:
        """This readout as plain data, for compiled builds (:meth:`from_spec` reads it back)."""
        return {"factory": "cx_bodysize.output:DecisionNeuron", "params": to_dict(self.params)}

    @classmethod
    def from_spec(cls, spec: dict) -> DecisionNeuron:
        """The readout of :meth:`to_spec`."""
        return cls(from_dict(DecisionParams, spec["params"]))

    def build(self, pb_params, layer2, clock, codeobj_class, batch: int) -> _State:
        """Create one decision neuron per estimate and its synapses from layer 2.

        Called by :class:`~cx_bodysize.pb.ParallaxNetwork` when it builds a network of
        ``batch`` estimates on ``clock``; returns the state holding the Brian2 objects.
        """
        p, n = self.params, pb_params.n
        mV, ms = b2.mV, b2.ms
        eqs = """
        I_A = -g_A*V_th : volt/second
        I_D : volt/second
        V_th : volt
        stop_enabled : 1 (shared)
        """
        group = make_izhikevich_group(
            batch,
            p.neuron,
            extra_equations=eqs,
            extra_current="+ I_D + I_A",
            clock=clock,
            codeobj_class=codeobj_class,
            name="decision",
            shared_params=True,
        )
        group.namespace["g_A"] = p.g_A / ms
        # Each layer-2 neuron of an estimate projects to that estimate's decision neuron;
        # the winner's spike sets the drive (a latched current, as the paper's "input
        # current proportional to the index"). The larger drive wins if two layer-2 neurons
        # fire in one step, whatever the order of execution.
        pre = np.arange(n * batch)
        drive = np.tile(p.drive(np.arange(n), n), batch) * mV / ms
        return _driven(layer2, group, pre, pre // n, drive, "decision", clock, codeobj_class)

    def inputs(self, batch: int | None = None, v_th=0.0) -> dict:
        """The per-run variables of the decision group, in SI base units.

        Parameters
        ----------
        batch : int, optional
            Estimates in the run (``v_th`` is broadcast to it); None only checks ``v_th``.
        v_th : float or array_like of float, mV
            V_th of every estimate, or one value per estimate.

        Returns
        -------
        dict
            ``{"V_th": values in volt}``.

        Raises
        ------
        ValueError
            If ``v_th`` is not real and finite, or does not fit the batch.
        """
        v = _real_array("v_th", v_th)
        if batch is not None:
            try:
                v = np.broadcast_to(v, (batch,))
            except ValueError:
                raise ValueError(
                    f"v_th must be a scalar or one value per estimate ({batch}), "
                    f"got shape {v.shape}"
                ) from None
        return {"V_th": v * 1e-3}

    @staticmethod
    def per_case_inputs(total: int, v_th=0.0) -> dict:
        """``v_th`` (mV) as one value per case, shape (total,), for chunked batches."""
        v = _real_array("v_th", v_th)
        try:
            return {"v_th": np.broadcast_to(v, (total,))}
        except ValueError:
            raise ValueError(
                f"v_th must be a scalar or one value per estimate ({total}), got shape {v.shape}"
            ) from None

    @staticmethod
    def collect_spikes(i: np.ndarray, t: np.ndarray, batch: int) -> dict:
        """Per-estimate results from the decision neurons' spikes (indices, times in ms).

        Returns fired, n_spikes, first_spike_ms (ms) and, for batches under 64, each
        estimate's spike times (``spike_times_ms``, else None).
        """
        i = np.asarray(i, dtype=int)
        t = np.asarray(t, dtype=float)
        n_spikes = np.bincount(i, minlength=batch)
        first = np.full(batch, np.nan)
        per = np.empty(batch, dtype=object)  # None unless the batch is small
        if batch < 64:
            for b in range(batch):
                per[b] = t[i == b]
        if i.size:
            order = np.lexsort((t, i))
            keep = np.ones(order.size, dtype=bool)
            keep[1:] = i[order][1:] != i[order][:-1]
            first[i[order][keep]] = t[order][keep]
        return {
            "fired": n_spikes > 0,
            "n_spikes": n_spikes,
            "first_spike_ms": first,
            "spike_times_ms": per,
        }


def check_names(names) -> tuple[str, ...]:
    """Output-neuron names as a tuple: unique Python identifiers (``steps0``, ``passable``).

    A name is used as a key of model files and a column of tables, so it is restricted to
    what is safe there: letters, digits and ``_``, not starting with a digit (no spaces, no
    NUL, no ``/`` or ``..``), at most :data:`NAME_MAX_CHARS` characters; at most
    :data:`NAMES_MAX` names.

    Raises
    ------
    TypeError
        For names that are not a sequence, or a name that is not a string.
    ValueError
        For no names, too many, an empty, non-identifier or too long name, or a duplicate,
        naming it.
    """
    return _check_names(names, "names")


def _check_names(names, label: str) -> tuple[str, ...]:
    """:func:`check_names`, its messages starting with ``label`` (``"OutputNeurons.names"``)."""
    if isinstance(names, str | bytes) or not hasattr(names, "__iter__"):
        raise ParamTypeError(f"{label} must be a sequence of strings, got {names!r}")
    out = tuple(names)
    if not out:
        raise ParamError(f"{label} must name at least one output neuron, got {names!r}")
    if len(out) > NAMES_MAX:
        raise ParamError(f"{label} must name at most {NAMES_MAX} output neurons, got {len(out)}")
    for name in out:
        if not isinstance(name, str):
            raise ParamTypeError(f"{label} must hold non-empty strings, got {name!r}")
        if not name:
            raise ParamError(f"{label} must hold non-empty strings, got {name!r}")
        if not name.isidentifier():
            raise ParamError(
                f"{label} must hold Python identifiers (letters, digits and _, not starting "
                f"with a digit; no spaces, NUL or '/'), got {name!r}"
            )
        if len(name) > NAME_MAX_CHARS:
            raise ParamError(
                f"{label} must hold names of at most {NAME_MAX_CHARS} characters, "
                f"got {name[:20]!r}... ({len(name)} characters)"
            )
    seen = set()
    for name in out:
        if name in seen:
            raise ParamError(f"{label} must be unique, got {name!r} twice")
        seen.add(name)
    return out


class OutputNeurons:
    """A readout of several named decision neurons per estimate, each with its own V_th.

    Every neuron is the decision neuron of :class:`DecisionNeuron` (class 2, I_A = -g_A V_th,
    driven by the layer-2 winner through its own synapses, ``drive_offset + g_D (N-1-w)/(N-1)``)
    and reads the same PB; each has its own V_th input and may have its own g_A, g_D and
    drive offset. So one PB run gives every neuron's decision: the paper's "multiple output
    neurons that can be separately tuned in order to represent different aspects".

    Parameters
    ----------
    names : sequence of str
        The neurons, in order (e.g. ``("steps0", "steps1", "steps2", "steps3")``).
    params : DecisionParams or sequence of DecisionParams, optional
        One for all, or one per neuron (default ``DecisionParams()``). All must share one
        neuron type (``params.neuron``): the group's Izhikevich parameters are shared.

    Notes
    -----
    Its per-run input is ``v_th`` (mV): shape (M,) for M neurons, or (batch, M). It reports
    ``fired``, ``n_spikes`` and ``first_spike_ms`` of shape (batch, M) and, for batches
    under 64, each neuron's spike times (``spike_times_ms``, an object array (batch, M)).
    Its runs are not stopped at a first spike (every neuron's decision is wanted), so a
    decision runs the whole window.
    """

    #: The group's per-run variables.
    input_variables = ("V_th",)
    #: Early stop at the first output spike would cut the other neurons' decisions short.
    stops_at_first_spike = False

    def __init__(self, names, params=None) -> None:
        self.names = _check_names(names, "OutputNeurons.names")
        m = len(self.names)
        if params is None:
            params = DecisionParams()
        if isinstance(params, DecisionParams):
            params = (params,) * m
        params = tuple(params)
        if len(params) != m or not all(isinstance(p, DecisionParams) for p in params):
            raise ValueError(
                f"params must be one DecisionParams or one per neuron ({m}), got {params!r}"
            )
        if len({p.neuron for p in params}) != 1:
            raise ValueError("every output neuron must have the same neuron type (params.neuron)")
        self.params = params

    def __repr__(self) -> str:
        return f"OutputNeurons({list(self.names)!r})"

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, OutputNeurons)
            and other.names == self.names
            and other.params == self.params
        )

    def __hash__(self) -> int:
        return hash((self.names, self.params))

    @property
    def size(self) -> int:
        """M, the number of output neurons."""
        return len(self.names)

    def to_spec(self) -> dict:
        """This readout as plain data, for compiled builds (:meth:`from_spec` reads it back)."""
        return {
            "factory": "cx_bodysize.output:OutputNeurons",
            "names": list(self.names),
            "params": [to_dict(p) for p in self.params],
        }

    @classmethod
    def from_spec(cls, spec: dict) -> OutputNeurons:
        """The readout of :meth:`to_spec`."""
        return cls(spec["names"], [from_dict(DecisionParams, p) for p in spec["params"]])

    def build(self, pb_params, layer2, clock, codeobj_class, batch: int) -> _State:
        """Create M output neurons per estimate and their synapses from layer 2."""
        n, m = pb_params.n, self.size
        mV, ms = b2.mV, b2.ms
        eqs = """
        I_A = -g_A*V_th : volt/second
        g_A : 1/second (constant)
        I_D : volt/second
        V_th : volt
        """
        group = make_izhikevich_group(
            batch * m,
            self.params[0].neuron,
            extra_equations=eqs,
            extra_current="+ I_D + I_A",
            clock=clock,
            codeobj_class=codeobj_class,
            name="outputs",
            shared_params=True,
        )
        group.g_A = np.tile([p.g_A for p in self.params], batch) / ms
        # Layer-2 neuron i of estimate b projects to every output neuron (b, j), with
        # output j's own drive for winner i; the larger drive wins within a step.
        b_idx, j_idx, i_idx = np.meshgrid(
            np.arange(batch), np.arange(m), np.arange(n), indexing="ij"
        )
        drives = np.stack([p.drive(np.arange(n), n) for p in self.params])  # (m, n)
        return _driven(
            layer2,
            group,
            (b_idx * n + i_idx).ravel(),
            (b_idx * m + j_idx).ravel(),
            np.broadcast_to(drives, (batch, m, n)).ravel() * mV / ms,
            "outputs",
            clock,
            codeobj_class,
        )

    def _v_th(self, v_th, rows: int | None) -> np.ndarray:
        v = _real_array("v_th", v_th)
        m = self.size
        if v.ndim == 0:
            v = np.full(m, float(v))
        if v.shape[-1:] != (m,) or v.ndim > 2:
            raise ValueError(
                f"v_th must be one value per output neuron ({m}: {', '.join(self.names)}) or "
                f"an array (estimates, {m}), got shape {v.shape}"
            )
        if rows is None:
            return v
        try:
            return np.broadcast_to(v, (rows, m))
        except ValueError:
            raise ValueError(
                f"v_th must have one row per estimate ({rows}), got shape {v.shape}"
            ) from None

    def inputs(self, batch: int | None = None, v_th=0.0) -> dict:
        """The per-run variables, in SI base units: ``{"V_th": (batch * M,) in volt}``.

        ``v_th`` (mV): a scalar, one value per neuron (M,), or (batch, M).
        """
        v = self._v_th(v_th, batch)
        return {"V_th": np.ascontiguousarray(v).ravel() * 1e-3}

    def per_case_inputs(self, total: int, v_th=0.0) -> dict:
        """``v_th`` (mV) as one row per case, shape (total, M), for chunked batches."""
        return {"v_th": self._v_th(v_th, total)}

    def collect_spikes(self, i: np.ndarray, t: np.ndarray, batch: int) -> dict:
        """Per estimate and neuron: fired, n_spikes, first_spike_ms (ms), each (batch, M);
        and for batches under 64 the spike times (``spike_times_ms``, object (batch, M))."""
        m = self.size
        flat = DecisionNeuron.collect_spikes(i, t, batch * m)
        out = {key: np.asarray(flat[key]).reshape(batch, m) for key in ("fired", "n_spikes")}
        out["first_spike_ms"] = np.asarray(flat["first_spike_ms"]).reshape(batch, m)
        per = flat["spike_times_ms"]
        if batch * m < 64:
            out["spike_times_ms"] = per.reshape(batch, m)
        else:
            i = np.asarray(i, dtype=int)
            t = np.asarray(t, dtype=float)
            times = np.empty((batch, m), dtype=object)
            if batch < 64:
                for b in range(batch):
                    for j in range(m):
                        times[b, j] = t[i == b * m + j]
            out["spike_times_ms"] = times
        return out
