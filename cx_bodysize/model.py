"""The body-size model: the PB parallax network, output neurons and Eq. 3, as one object.

This is the body-size model of the paper's Fig. 3: parallax angles in, a reach/no-reach
decision out, and a threshold V_th learned from the outcome of the robot's own actions.
It knows nothing of robots: the agent (``robot_bridge.agent``) feeds it angles and
outcomes. One model (:class:`OutputModel`) with two faces: :class:`BodySizeModel`, the
paper's one decision neuron with scalar attributes, and :class:`MultiOutputModel`, any
number of named output neurons (the paper's conclusion), with attributes by name.
"""

from __future__ import annotations

import json
import math
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cx_bodysize.geometry import validate_angles
from cx_bodysize.io import SCHEMA_VERSION, write_json
from cx_bodysize.output import DecisionNeuron, DecisionParams, _check_names
from cx_bodysize.pb import ParallaxEstimate, ParallaxNetwork, ParallaxParams
from cx_bodysize.plasticity import (
    V_TH_BOUND_MV,
    Outcome,
    PlasticityParams,
    classify,
    update_threshold,
)
from cx_bodysize.validation import (
    ParamError,
    ParamTypeError,
    check_bool,
    from_dict_strict,
    to_dict,
)

__all__ = [
    "Decision",
    "DecisionBatch",
    "BodySizeModel",
    "DEFAULT_PB_PARAMS",
    "MultiDecision",
    "MultiOutputModel",
    "OutputModel",
]

#: The decision network. The decision neuron fires up to ~30 ms after the layer-2 winner
#: (itself by ~40 ms): on the accuracy grid at 25 thresholds no decision neuron fired after
#: 63 ms in a 200 ms window, so a decision runs for 75 ms. dt = 0.2 ms gave the same
#: decisions as 0.05 ms in 99.9% of those cases (``benchmarks/window_dt.py``).
DEFAULT_PB_PARAMS = ParallaxParams(window_ms=75.0, dt_ms=0.2)
#: The file kind of 0.x's BodySizeModel (still read); both models now save ``_MULTI_KIND``.
_KIND = "body_size_model"
_MULTI_KIND = "multi_output_model"
#: The name of a BodySizeModel's one decision neuron in files.
SINGLE = "reach"


@dataclass(frozen=True)
class Decision:
    """One reach/no-reach decision.

    Attributes
    ----------
    alpha, beta : float, rad
        The parallax angles.
    k : float
        Decoded D/E (NaN when out of the network's range).
    winner : int
        The PB layer-2 winner (0-based), -1 if none fired.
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
    winner: int
    fired: bool
    explore: bool
    v_th: float
    output_spikes: np.ndarray = field(repr=False)
    estimate: ParallaxEstimate = field(repr=False)

    @property
    def reach(self) -> bool:
        """Whether the robot should attempt the catch (fired, or exploring)."""
        return self.fired or self.explore


@dataclass(frozen=True)
class DecisionBatch:
    """Many reach/no-reach decisions at one V_th, from one batched network run (no
    exploration, no learning): each field an array of shape (n,) but ``v_th``.

    Attributes
    ----------
    alpha, beta : ndarray of float, rad
        The parallax angles.
    k : ndarray of float
        Decoded D/E (NaN when out of the network's range).
    winner : ndarray of int
        The PB layer-2 winner (0-based), -1 if none fired.
    fired : ndarray of bool
        Whether the decision neuron fired ("reachable").
    first_spike_ms : ndarray of float, ms
        The decision neuron's first spike, NaN where it was silent.
    v_th : float, mV
        The threshold of every decision.
    """

    alpha: np.ndarray
    beta: np.ndarray
    k: np.ndarray
    winner: np.ndarray
    fired: np.ndarray
    first_spike_ms: np.ndarray
    v_th: float

    def __len__(self) -> int:
        return int(self.fired.size)

    def to_dict(self) -> dict:
        """Plain lists and numbers (JSON-ready; NaN stays NaN)."""
        out = {f: np.asarray(getattr(self, f)).tolist() for f in _BATCH_ARRAYS}
        out["v_th"] = float(self.v_th)
        return out


_BATCH_ARRAYS = ("alpha", "beta", "k", "winner", "fired", "first_spike_ms")


#: The most Eq. 3 updates a model may count (a file with more is refused): at a
#: thousand trials a second, about 30 years of them.
TRIALS_MAX = 10**12
#: The largest model file read (a model of 1000 output neurons is about 1 MB).
MODEL_FILE_MAX_BYTES = 16 * 2**20
_UINT128 = 2**128


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 120 else f"{text[:100]}... ({len(text)} characters)"


def _safe_repr(obj) -> str:
    """``repr(obj)``, or its class name if a broken state makes repr fail."""
    try:
        return repr(obj)
    except Exception:
        return type(obj).__name__


def _check_v_th(v_th, label: str, context: str) -> float:
    """A saved or loaded V_th: a finite number (mV) within +-V_TH_BOUND_MV."""
    if isinstance(v_th, bool | np.bool_) or not isinstance(
        v_th, int | float | np.integer | np.floating
    ):
        raise ParamTypeError(f"{context}: {label} must be a finite number (mV), got {_short(v_th)}")
    try:
        x = float(v_th)
    except OverflowError:  # an int past float's range
        x = math.inf
    if not math.isfinite(x) or abs(x) > V_TH_BOUND_MV:
        raise ParamError(
            f"{context}: {label} must be a finite number (mV) in "
            f"[-{V_TH_BOUND_MV:g}, {V_TH_BOUND_MV:g}], got {_short(v_th)}"
        )
    return x


def _check_trials(trials, label: str, context: str) -> int:
    if isinstance(trials, bool | np.bool_) or not isinstance(trials, int | np.integer):
        raise ParamTypeError(f"{context}: {label} must be an integer >= 0, got {_short(trials)}")
    if not 0 <= trials <= TRIALS_MAX:
        raise ParamError(
            f"{context}: {label} must be an integer in [0, {TRIALS_MAX:_}], got {_short(trials)}"
        )
    return int(trials)


def _check_rng_state(state, label: str, context: str) -> dict:
    """A PCG64 state as ``Generator.bit_generator.state`` gives it, checked field by field
    (numpy itself raises OverflowError for a number out of range, or takes an even
    increment no PCG64 has)."""

    def fail(field: str, rule: str, value, error: type = ParamError) -> ParamError:
        return error(f"{context}: {label}.rng_state{field} must be {rule}, got {_short(value)}")

    def _int(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    keys = {"bit_generator", "state", "has_uint32", "uinteger"}
    if isinstance(state, dict) and state.get("bit_generator", "PCG64") != "PCG64":
        rule = "'PCG64' (the generator a model file holds)"
        raise fail(".bit_generator", rule, state["bit_generator"])
    if not isinstance(state, dict) or set(state) != keys:
        rule = "a table of " + ", ".join(sorted(keys)) + " (a PCG64 state)"
        raise fail("", rule, state, ParamTypeError if not isinstance(state, dict) else ParamError)
    inner = state["state"]
    if not isinstance(inner, dict) or set(inner) != {"inc", "state"}:
        raise fail(".state", "a table of inc, state", inner)
    for key in ("state", "inc"):
        v = inner[key]
        if not _int(v) or not 0 <= v < _UINT128:
            raise fail(f".state.{key}", "an integer in [0, 2**128)", v)
    if inner["inc"] % 2 == 0:
        raise fail(".state.inc", "odd (every PCG64 increment is)", inner["inc"])
    if not _int(state["has_uint32"]) or state["has_uint32"] not in (0, 1):
        raise fail(".has_uint32", "the integer 0 or 1", state["has_uint32"])
    if not _int(state["uinteger"]) or not 0 <= state["uinteger"] < 2**32:
        raise fail(".uinteger", "an integer in [0, 2**32)", state["uinteger"])
    return state


def _set_rng_state(rng: np.random.Generator, state: dict, label: str, context: str) -> None:
    _check_rng_state(state, label, context)
    try:
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError, OverflowError) as exc:  # not expected once checked
        raise ParamError(f"{context}: {label}.rng_state is not a valid state: {exc}") from None


class _DuplicateKey(Exception):
    pass


class _NotJsonConstant(Exception):
    pass


def _unique_pairs(pairs: list) -> dict:
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def _no_constant(name: str):
    raise _NotJsonConstant(name)


def _read_model_file(path: str | Path, kinds: tuple[str, ...]) -> dict:
    """A model file's JSON object, read strictly: a regular UTF-8 file of at most
    ``MODEL_FILE_MAX_BYTES``, valid JSON without NaN or Infinity and without a key given
    twice, with this package's schema and one of ``kinds``. Every error names ``path``."""
    where = repr(str(path))
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise ValueError(f"cannot read {where}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"cannot read {where}: it is not a regular file")
    if st.st_size > MODEL_FILE_MAX_BYTES:
        raise ValueError(
            f"{where} is {st.st_size:_} bytes; a model file is at most "
            f"{MODEL_FILE_MAX_BYTES:_} bytes"
        )
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MODEL_FILE_MAX_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"cannot read {where}: {exc.strerror}") from None
    if len(raw) > MODEL_FILE_MAX_BYTES:
        raise ValueError(
            f"{where} is over {MODEL_FILE_MAX_BYTES:_} bytes, the most a model file is"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{where} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    try:
        data = json.loads(text, object_pairs_hook=_unique_pairs, parse_constant=_no_constant)
    except _DuplicateKey as exc:
        raise ValueError(
            f"{where} gives the key {exc.args[0]!r} twice (each key of a model file once)"
        ) from None
    except _NotJsonConstant as exc:
        raise ValueError(f"{where} holds {exc.args[0]}, which is not a JSON number") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise ValueError(f"{where} is not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of over 4300 digits
        raise ValueError(f"{where} is not valid JSON ({exc})") from None
    if not isinstance(data, dict) or "schema" not in data or "kind" not in data:
        raise ValueError(f"{where} is not a cx_bodysize file (no schema/kind fields)")
    if not isinstance(data["kind"], str) or data["kind"] not in kinds:
        wanted = " or ".join(repr(k) for k in kinds)
        raise ValueError(f"{where} holds a {_short(data['kind'])}, not a {wanted}")
    schema = data["schema"]
    if isinstance(schema, bool) or not isinstance(schema, int) or schema != SCHEMA_VERSION:
        raise ValueError(
            f"{where} has schema {_short(schema)}; this version reads schema {SCHEMA_VERSION}"
        )
    return data


def _check_fields(data: dict, fields: tuple[str, ...], where: str) -> None:
    """Every field of a model file there, and no other."""
    for key in fields:
        if key not in data:
            raise ValueError(f"{where} lacks the field {key!r}")
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(
            f"{where} has the unknown field {unknown[0]!r}; a {data['kind']} file has the "
            f"fields {', '.join(fields)}"
        )


_FIELDS = (
    "schema",
    "kind",
    "v_th",
    "trials",
    "pb_params",
    "decision_params",
    "plasticity",
    "rng_state",
)


class OutputModel:
    """The one model behind :class:`BodySizeModel` and :class:`MultiOutputModel`.

    One PB network and named output neurons, each a decision neuron with its own V_th and
    its own Eq. 3; one network run decides for all of them. Both public classes are this
    model: :class:`BodySizeModel` is its one-neuron case (the paper's decision neuron,
    named ``"reach"``), with scalar attributes (``v_th`` a float, ``fired`` a bool) and a
    decision run that can stop at the first output spike; :class:`MultiOutputModel` is the
    case of any number of neurons, with attributes by name. They share the network, Eq. 3,
    the decision boundaries, copying, and one save format (:meth:`save` writes a
    ``multi_output_model`` file for both; either class loads the other's files, and the
    ``body_size_model`` files of 0.x still load).

    Not made directly: construct one of the two classes.
    """

    #: The class name that labels this model's values in errors.
    _label = "OutputModel"

    def _init_core(self, names, pb_params, seed, engine):
        """The state every model has; the parameters by neuron are each face's
        (:meth:`_params_by_name`)."""
        self.names = names
        self.pb_params = pb_params
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._engine = engine
        self._net: ParallaxNetwork | None = None

    def _share(self, network: ParallaxNetwork | None) -> None:
        """Use an already built network, if it has this model's PB and readout."""
        if network is None:
            return
        if (
            not isinstance(network, ParallaxNetwork)
            or network.params != self.pb_params
            or getattr(network, "readout", None) != self.readout
        ):
            raise ValueError(
                "network must be a ParallaxNetwork with this model's pb_params and its "
                f"readout, {self.readout!r}, got {network!r}"
            )
        self._net = network

    @property
    def network(self) -> ParallaxNetwork:
        """The PB network with this model's output neurons as its readout (built on first
        use)."""
        if self._net is None:
            self._net = ParallaxNetwork(self.pb_params, engine=self._engine, readout=self.readout)
        return self._net

    # -- the state by output neuron (each class keeps its own face of it) -------------------
    def _v_by_name(self) -> dict:
        raise NotImplementedError

    def _trials_by_name(self) -> dict:
        raise NotImplementedError

    def _set_state(self, v_th: dict, trials: dict) -> None:
        raise NotImplementedError

    def _params_by_name(self) -> tuple[dict, dict]:
        """The decision parameters and Eq. 3's parameters by neuron, from the face's own
        attributes (so that setting them, e.g. ``model.plasticity = ...``, takes effect)."""
        raise NotImplementedError

    def _fires_2d(self, alphas, betas, v_th) -> np.ndarray:
        """Whether each output neuron fires, shape (n, M)."""
        raise NotImplementedError

    # -- Eq. 3 and the boundaries, once ---------------------------------------------------
    def _eq3(self, name: str, fired: bool, attempted: bool, success: bool | None) -> Outcome:
        """Eq. 3 for neuron ``name``: the outcome's case, the new V_th, one more trial."""
        outcome = classify(fired, attempted, success)
        v, n = dict(self._v_by_name()), dict(self._trials_by_name())
        v[name] = update_threshold(v[name], outcome, self._params_by_name()[1][name])
        n[name] += 1
        self._set_state(v, n)
        return outcome

    def _boundaries(self, v_th, alpha: float) -> dict:
        """Each neuron's decision boundary in k = D/E (one batched run): midway between
        its last firing and first silent k on the network's own grid (one k between each
        pair of gains); NaN if it fires nowhere, the network's k_max if everywhere."""
        p = self.pb_params
        ks = p.gains[:-1] + p.gain_step / 2
        ks = ks[np.sin(alpha) / ks < 1]
        betas = alpha + np.arcsin(np.sin(alpha) / ks)
        fired = self._fires_2d(np.full(ks.size, alpha), betas, v_th)
        out = {}
        for j, name in enumerate(self.names):
            f = fired[:, j]
            if not f.any():
                out[name] = math.nan
            elif f.all():
                out[name] = float(p.k_max)
            else:
                out[name] = float(ks[int(np.flatnonzero(f).max())] + p.gain_step / 2)
        return out

    def _like(self, network: ParallaxNetwork | None) -> OutputModel:
        """A fresh model of the same parameters, sharing ``network``."""
        raise NotImplementedError

    def copy(self):
        """An independent copy (V_th, trials, RNG state); the built network is shared."""
        new = self._like(self._net)
        new._set_state(dict(self._v_by_name()), dict(self._trials_by_name()))
        new.rng.bit_generator.state = self.rng.bit_generator.state
        return new

    # -- one save format ------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Everything needed to continue learning, by output neuron: the names, every V_th,
        the trials, the parameters and the RNG state (the ``multi_output_model`` format)."""
        v, n = self._v_by_name(), self._trials_by_name()
        dec, plast = self._params_by_name()
        return {
            "names": list(self.names),
            "v_th": {k: v[k] for k in self.names},
            "trials": {k: n[k] for k in self.names},
            "pb_params": to_dict(self.pb_params),
            "decision_params": {k: to_dict(dec[k]) for k in self.names},
            "plasticity": {k: to_dict(plast[k]) for k in self.names},
            "rng_state": self.rng.bit_generator.state,
        }

    def _check_savable(self, context: str) -> None:
        raise NotImplementedError

    def save(self, path: str | Path) -> Path:
        """Write the model as JSON (schema-tagged, the ``multi_output_model`` format),
        atomically.

        Raises
        ------
        ValueError
            If the state could not be loaded again: a V_th not a finite number within
            +-1000 mV, a trial count not a whole number in [0, 10**12], or the generator
            not a PCG64 (the one :meth:`BodySizeModel.load` and
            :meth:`MultiOutputModel.load` restore); nothing is written then.
        """
        context = f"cannot save {_safe_repr(self)}"
        self._check_savable(context)
        _check_rng_state(self.rng.bit_generator.state, self._label, context)
        return write_json(path, self.to_dict(), kind=_MULTI_KIND)

    @classmethod
    def _read(cls, path: str | Path, want: list | None) -> dict:
        """A model file of either kind, checked strictly, as plain state by neuron:
        ``names``, ``pb``, ``dec``, ``plast``, ``v_th``, ``trials``, ``rng_state``.

        A ``body_size_model`` file (0.x) is one neuron, named ``want[0]`` when one name is
        wanted and ``"reach"`` otherwise."""
        where = repr(str(path))
        data = _read_model_file(path, (_MULTI_KIND, _KIND))
        label = cls._label
        if data["kind"] == _KIND:
            _check_fields(data, _FIELDS, where)
            name = want[0] if want and len(want) == 1 else "reach"
            if want is not None and want != [name]:
                raise ValueError(f"{where} holds one output neuron (a BodySizeModel), not {want}")
            tables = {
                "v_th": {name: data["v_th"]},
                "trials": {name: data["trials"]},
                "decision_params": {name: data["decision_params"]},
                "plasticity": {name: data["plasticity"]},
            }
            found, labels = [name], {name: ""}
        else:
            _check_fields(data, ("names", *_FIELDS), where)
            try:
                found = list(_check_names(data["names"], f"{label}.names"))
            except ValueError as exc:
                raise type(exc)(f"{where}: {exc}") from None
            if want is not None and want != found:
                raise ValueError(f"{where} holds the output neurons {found}, not {want}")
            for key in ("v_th", "trials", "decision_params", "plasticity"):
                by_name = data[key]
                if not isinstance(by_name, dict):
                    raise ParamTypeError(
                        f"{where}: {label}.{key} must be a table by output neuron, "
                        f"got {_short(by_name)}"
                    )
                extra = [n for n in by_name if n not in found]
                missing = [n for n in found if n not in by_name]
                if extra or missing:
                    what = f"the extra neuron {extra[0]!r}" if extra else f"no {missing[0]!r}"
                    raise ParamError(
                        f"{where}: {label}.{key} must name exactly the output neurons "
                        f"{found}, got {list(by_name)} ({what})"
                    )
            tables = {key: data[key] for key in ("v_th", "trials", "decision_params", "plasticity")}
            labels = {n: f"[{n!r}]" for n in found}
        body = data["kind"] == _KIND

        def params(cls: type, key: str) -> dict:
            return {
                n: from_dict_strict(
                    cls, tables[key][n], source=where, prefix=f"{key}." if body else f"{key}.{n}."
                )
                for n in found
            }

        state = {
            "names": found,
            "pb": from_dict_strict(
                ParallaxParams, data["pb_params"], source=where, prefix="pb_params."
            ),
            "dec": params(DecisionParams, "decision_params"),
            "plast": params(PlasticityParams, "plasticity"),
            "v_th": {
                n: _check_v_th(tables["v_th"][n], f"{label}.v_th{labels[n]}", where) for n in found
            },
            "trials": {
                n: _check_trials(tables["trials"][n], f"{label}.trials{labels[n]}", where)
                for n in found
            },
            "rng_state": _check_rng_state(data["rng_state"], label, where),
            "where": where,
        }
        return state

    def _restore(self, state: dict) -> None:
        self._set_state(state["v_th"], state["trials"])
        _set_rng_state(self.rng, state["rng_state"], self._label, state["where"])


class BodySizeModel(OutputModel):
    """The learned body model: distance by parallax, and a threshold learned by Eq. 3.

    The one-neuron case of the model (:class:`OutputModel`): its decision neuron is the
    paper's, named ``"reach"`` in files, and its attributes are scalars.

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
    name : str
        The decision neuron's name in files (default ``"reach"``; a one-neuron
        :class:`MultiOutputModel` file keeps its own when loaded).

    Examples
    --------
    >>> model = BodySizeModel(seed=0)
    >>> d = model.decide(0.9, 1.3)            # doctest: +SKIP
    >>> outcome = model.learn(d, success=False)   # fired but not taken: V_th rises
    """

    _label = "BodySizeModel"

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
        name: str = SINGLE,
    ) -> None:
        self.stop_early = check_bool("BodySizeModel", "stop_early", stop_early)
        (name,) = _check_names((name,), "BodySizeModel.name")
        pb = DEFAULT_PB_PARAMS if pb_params is None else pb_params
        dec = DecisionParams() if decision_params is None else decision_params
        plast = PlasticityParams() if plasticity is None else plasticity
        for label, value, cls in (
            ("pb_params", pb, ParallaxParams),
            ("decision_params", dec, DecisionParams),
            ("plasticity", plast, PlasticityParams),
        ):
            if not isinstance(value, cls):
                raise ValueError(f"{label} must be {cls.__name__}, got {value!r}")
        self.decision_params = dec
        self.plasticity = plast
        self._init_core((name,), pb, seed, engine)
        self._share(network)
        self.v_th = float(plast.v_th_init)
        self.trials = 0

    def __repr__(self) -> str:
        return f"BodySizeModel(v_th={self.v_th:.3f} mV, trials={self.trials})"

    @property
    def readout(self) -> DecisionNeuron:
        """The decision neuron of ``decision_params``, the network's readout."""
        return DecisionNeuron(self.decision_params)

    def _params_by_name(self) -> tuple[dict, dict]:
        return {self.names[0]: self.decision_params}, {self.names[0]: self.plasticity}

    def _v_by_name(self) -> dict:
        return {self.names[0]: self.v_th}

    def _trials_by_name(self) -> dict:
        return {self.names[0]: self.trials}

    def _set_state(self, v_th: dict, trials: dict) -> None:
        (self.v_th,), (self.trials,) = v_th.values(), trials.values()

    def _fires_2d(self, alphas, betas, v_th) -> np.ndarray:
        return self.fires_batch(alphas, betas, v_th)[:, None]

    def _like(self, network):
        return BodySizeModel(
            self.pb_params,
            self.decision_params,
            self.plasticity,
            engine=self._engine,
            network=network,
            stop_early=self.stop_early,
            name=self.names[0],
        )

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

        Raises
        ------
        TypeError
            If ``explore`` or ``stop_early`` is neither a bool (``numpy.bool_`` too) nor
            None: ``explore="no"`` is refused, not read as true.
        """
        explore = check_bool("BodySizeModel.decide", "explore", explore, none=True)
        stop_early = check_bool("BodySizeModel.decide", "stop_early", stop_early, none=True)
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
            explore=explore and not fired,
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

        Raises
        ------
        TypeError
            If ``decision`` is not a Decision, or ``success`` neither a bool nor None.
        ValueError
            If ``success`` does not fit the decision (None after an attempt, or given
            without one).
        """
        if not isinstance(decision, Decision):
            raise ParamTypeError(
                f"BodySizeModel.learn.decision must be a Decision, got {decision!r}"
            )
        success = check_bool("BodySizeModel.learn", "success", success, none=True)
        if decision.reach and success is None:
            raise ValueError("this decision called for an attempt: give success=True or False")
        if not decision.reach and success is not None:
            raise ValueError(f"no attempt was called for, but success={success!r} was given")
        return self._eq3(self.names[0], decision.fired, decision.reach, success)

    def decide_batch(self, alphas, betas, v_th: float | None = None) -> DecisionBatch:
        """Many decisions in one batched network run, as :meth:`decide` would make them
        without exploration and without learning.

        Parameters
        ----------
        alphas, betas : array_like of float, rad, shape (n,)
            Parallax angle pairs.
        v_th : float, mV, optional
            The threshold to use (default: the model's V_th).

        Returns
        -------
        DecisionBatch
        """
        v = self.v_th if v_th is None else float(v_th)
        batch = self.network.run_batch(alphas, betas, v_th=v)
        return DecisionBatch(
            alpha=np.atleast_1d(np.asarray(alphas, dtype=float)),
            beta=np.atleast_1d(np.asarray(betas, dtype=float)),
            k=np.asarray(batch.k, dtype=float),
            winner=np.asarray(batch.winner, dtype=int),
            fired=np.asarray(batch.readout["fired"], dtype=bool),
            first_spike_ms=np.asarray(batch.readout["first_spike_ms"], dtype=float),
            v_th=v,
        )

    def fires_batch(self, alphas, betas, v_th: float | None = None) -> np.ndarray:
        """Whether the decision neuron fires for many angle pairs (no exploration, no
        learning): the ``fired`` of :meth:`decide_batch` (same arguments, angles in rad and
        ``v_th`` in mV), an ndarray of bool of shape (n,)."""
        return self.decide_batch(alphas, betas, v_th).fired

    def boundary_k(self, v_th: float | None = None, alpha: float = math.radians(45.0)) -> float:
        """The decision boundary in k = D/E: midway between the last firing and first silent k.

        ``v_th`` (mV) defaults to the model's; ``alpha`` (rad) is the angle the grid of k is
        realised with.

        Evaluated on the network's own grid (one k between each pair of gains), with one
        batched run. NaN if it fires nowhere; the network's k_max if it fires everywhere.
        """
        return self._boundaries(v_th, alpha)[self.names[0]]

    def _check_savable(self, context: str) -> None:
        _check_v_th(self.v_th, "BodySizeModel.v_th", context)
        _check_trials(self.trials, "BodySizeModel.trials", context)

    @classmethod
    def load(cls, path: str | Path, *, engine: str | None = None) -> BodySizeModel:
        """Read a model written by :meth:`save` (or by a one-neuron
        :class:`MultiOutputModel`, or a ``body_size_model`` file of 0.x), strictly.

        The file must hold every field :meth:`save` writes and no other (every parameter
        too: none takes its default), each key once, exactly one output neuron, V_th a
        finite number within +-1000 mV, the trial count in [0, 10**12] and a valid PCG64
        ``rng_state``.

        Raises
        ------
        ValueError
            For a missing, unreadable, corrupt or foreign file, a file of more than one
            output neuron, or invalid contents, naming the file, the field and the value
            (``TypeError``, also a ``ValueError``, for a value of the wrong type).
        """
        state = cls._read(path, None)
        if len(state["names"]) != 1:
            raise ValueError(
                f"{state['where']} holds the output neurons {state['names']}; a BodySizeModel "
                "has one (load it with MultiOutputModel.load)"
            )
        (name,) = state["names"]
        model = cls(state["pb"], state["dec"][name], state["plast"][name], engine=engine, name=name)
        model._restore(state)
        return model


_MULTI_KIND = "multi_output_model"


@dataclass(frozen=True)
class MultiDecision:
    """The decisions of every output neuron for one pair of angles (one PB run).

    Attributes
    ----------
    alpha, beta : float, rad
        The parallax angles.
    k : float
        Decoded D/E (NaN when out of the network's range).
    winner : int
        The PB layer-2 winner (0-based), -1 if none fired.
    names : tuple of str
        The output neurons, in order.
    fired : dict of str -> bool
        Whether each output neuron fired.
    v_th : dict of str -> float, mV
        The thresholds the decisions were made with.
    output_spikes : dict of str -> ndarray, ms
        Each output neuron's spike times.
    estimate : ParallaxEstimate
        The PB run behind them.
    """

    alpha: float
    beta: float
    k: float
    winner: int
    names: tuple
    fired: dict
    v_th: dict
    output_spikes: dict = field(repr=False)
    estimate: ParallaxEstimate = field(repr=False)

    def first_fired(self, names=None) -> str | None:
        """The first of ``names`` (default: all, in order) whose neuron fired, or None."""
        for name in self.names if names is None else names:
            if self.fired[name]:
                return name
        return None


def _per_neuron(value, names: tuple, cls: type, what: str) -> dict:
    """One parameter object for every neuron, or a mapping name -> object."""
    if isinstance(value, cls):
        return dict.fromkeys(names, value)
    if isinstance(value, dict):
        missing = [n for n in names if n not in value]
        extra = [n for n in value if n not in names]
        if missing or extra:
            raise ValueError(
                f"{what} must name exactly the output neurons {list(names)}, got {sorted(value)}"
            )
        bad = [n for n, v in value.items() if not isinstance(v, cls)]
        if bad:
            raise ValueError(f"{what}[{bad[0]!r}] must be {cls.__name__}, got {value[bad[0]]!r}")
        return {n: value[n] for n in names}
    raise ValueError(f"{what} must be {cls.__name__} or a dict of them by name, got {value!r}")


class MultiOutputModel(OutputModel):
    """One PB and several named output neurons, each with its own V_th and its own Eq. 3.

    The paper's conclusion names the extension: "multiple output neurons that can be
    separately tuned in order to represent different aspects", such as the reachability of
    an object within a given number of steps. Every neuron is a decision neuron of its own
    (its own V_th, its own drive from the PB winner, see :class:`~cx_bodysize.output.OutputNeurons`);
    one network run decides for all of them, and each learns only from the outcomes of the
    actions it led to (:meth:`learn`). What the neurons mean is the body's business: the
    model only names them. It is the model (:class:`OutputModel`) with its state by name;
    :class:`BodySizeModel` is its one-neuron case.

    Parameters
    ----------
    names : sequence of str
        The output neurons, in order: unique Python identifiers (see
        :func:`~cx_bodysize.output.check_names`).
    pb_params : ParallaxParams, optional
        The PB network (default as :class:`BodySizeModel`).
    decision_params : DecisionParams or dict of str -> DecisionParams, optional
        Every neuron's, or each neuron's.
    plasticity : PlasticityParams or dict of str -> PlasticityParams, optional
        Eq. 3 for every neuron, or for each; V_th starts at its ``v_th_init``.
    seed : int or numpy.random.Generator, optional
        Draws the exploratory attempts (:meth:`draw_explore`).
    engine : str, optional
        See :mod:`cx_bodysize.engine`.
    network : ParallaxNetwork, optional
        An already built network with this model's ``OutputNeurons`` readout, to share.

    Notes
    -----
    A decision runs the whole window: an early stop at the first output spike would cut
    the other neurons' decisions short.
    """

    _label = "MultiOutputModel"

    def __init__(
        self,
        names,
        pb_params: ParallaxParams | None = None,
        decision_params=None,
        plasticity=None,
        *,
        seed: int | np.random.Generator | None = None,
        engine: str | None = None,
        network: ParallaxNetwork | None = None,
    ) -> None:
        from cx_bodysize.output import OutputNeurons

        names = _check_names(names, "MultiOutputModel.names")
        pb = DEFAULT_PB_PARAMS if pb_params is None else pb_params
        if not isinstance(pb, ParallaxParams):
            raise ValueError(f"pb_params must be ParallaxParams, got {pb!r}")
        dec = _per_neuron(
            DecisionParams() if decision_params is None else decision_params,
            names,
            DecisionParams,
            "decision_params",
        )
        plast = _per_neuron(
            PlasticityParams() if plasticity is None else plasticity,
            names,
            PlasticityParams,
            "plasticity",
        )
        self.readout = OutputNeurons(names, [dec[n] for n in names])
        self._init_core(names, pb, seed, engine)
        self.decision_params = dec
        self.plasticity = plast
        self._share(network)
        self.v_th = {n: float(plast[n].v_th_init) for n in names}
        #: Eq. 3 updates applied to each neuron (its trials).
        self.trials = dict.fromkeys(names, 0)

    def __repr__(self) -> str:
        v = ", ".join(f"{n}={self.v_th[n]:.3f}" for n in self.names)
        return f"MultiOutputModel(v_th: {v} mV)"

    def _params_by_name(self) -> tuple[dict, dict]:
        return self.decision_params, self.plasticity

    def _v_by_name(self) -> dict:
        return self.v_th

    def _trials_by_name(self) -> dict:
        return self.trials

    def _set_state(self, v_th: dict, trials: dict) -> None:
        self.v_th, self.trials = v_th, trials

    def _fires_2d(self, alphas, betas, v_th) -> np.ndarray:
        return self.fires_batch(alphas, betas, v_th)

    def _like(self, network):
        return MultiOutputModel(
            self.names,
            self.pb_params,
            self.decision_params,
            self.plasticity,
            engine=self._engine,
            network=network,
        )

    def _check_name(self, name: str) -> str:
        if not isinstance(name, str):
            raise ParamTypeError(f"an output-neuron name must be a string, got {name!r}")
        if name not in self.v_th:
            raise ValueError(f"no output neuron {name!r}; this model has {list(self.names)}")
        return name

    def _v_th_array(self, v_th=None) -> np.ndarray:
        if v_th is None:
            v_th = self.v_th
        if isinstance(v_th, dict):
            missing = [n for n in self.names if n not in v_th]
            if missing:
                raise ValueError(f"v_th lacks the output neuron {missing[0]!r}")
            return np.array([float(v_th[n]) for n in self.names])
        return np.asarray(v_th, dtype=float)

    def decide(self, alpha: float, beta: float) -> MultiDecision:
        """Every output neuron's decision for a target seen at (alpha, beta) (rad)."""
        a, b = validate_angles(alpha, beta)
        est = self.network.estimate(a, b, v_th=self._v_th_array())
        fired = est.readout["fired"][0]
        spikes = est.readout["spike_times_ms"][0]
        return MultiDecision(
            alpha=a,
            beta=b,
            k=est.k,
            winner=est.winner,
            names=self.names,
            fired={n: bool(fired[j]) for j, n in enumerate(self.names)},
            v_th=dict(self.v_th),
            output_spikes={
                n: np.asarray(spikes[j] if spikes[j] is not None else [], dtype=float)
                for j, n in enumerate(self.names)
            },
            estimate=est,
        )

    def draw_explore(self, name: str) -> bool:
        """Whether to explore with neuron ``name`` now: True with its ``explore_prob``."""
        return bool(self.rng.random() < self.plasticity[self._check_name(name)].explore_prob)

    def learn(
        self, name: str, decision: MultiDecision, *, attempted: bool, success: bool | None
    ) -> Outcome:
        """Apply Eq. 3 to neuron ``name`` for the outcome of the action it led to.

        Parameters
        ----------
        name : str
            The neuron whose decision was acted on: the one whose firing led to the attempt,
            or the silent one an exploratory attempt tested.
        decision : MultiDecision
            From :meth:`decide`.
        attempted : bool
            Whether an attempt was made on this neuron's account.
        success : bool or None
            Whether it took the target; None without an attempt.

        Returns
        -------
        Outcome
            Eq. 3's case for this neuron (the others are unchanged).

        Raises
        ------
        TypeError
            If ``attempted`` is not a bool (``numpy.bool_`` too) or ``success`` neither a
            bool nor None: ``attempted="no"`` is refused, not counted as an attempt.
        ValueError
            For an unknown neuron, or an outcome that does not fit the decision.
        """
        self._check_name(name)
        attempted = check_bool("MultiOutputModel.learn", "attempted", attempted)
        success = check_bool("MultiOutputModel.learn", "success", success, none=True)
        if not isinstance(decision, MultiDecision):
            raise ParamTypeError(
                f"MultiOutputModel.learn.decision must be a MultiDecision, got {decision!r}"
            )
        return self._eq3(name, decision.fired[name], attempted, success)

    def fires_batch(self, alphas, betas, v_th=None) -> np.ndarray:
        """Whether each output neuron fires for many angle pairs: bool, shape (n, M).

        ``v_th`` (mV): a dict by name, one value per neuron, or (n, M); default the model's.
        """
        return np.asarray(
            self.network.run_batch(alphas, betas, v_th=self._v_th_array(v_th)).readout["fired"],
            dtype=bool,
        )

    def boundary_k(self, v_th=None, alpha: float = math.radians(45.0)) -> dict:
        """Each neuron's decision boundary in k = D/E, as :meth:`BodySizeModel.boundary_k`
        (one batched run for all of them): a dict by name."""
        return self._boundaries(v_th, alpha)

    def _check_savable(self, context: str) -> None:
        for key in ("v_th", "trials"):
            got = getattr(self, key)
            if not isinstance(got, dict) or sorted(got) != sorted(self.names):
                raise ParamError(
                    f"{context}: MultiOutputModel.{key} must be a dict with one entry for each "
                    f"of {list(self.names)}, got {_short(got)}"
                )
        for name in self.names:
            _check_v_th(self.v_th[name], f"MultiOutputModel.v_th[{name!r}]", context)
            _check_trials(self.trials[name], f"MultiOutputModel.trials[{name!r}]", context)

    @classmethod
    def load(cls, path: str | Path, *, names=None, engine: str | None = None) -> MultiOutputModel:
        """Read a model written by :meth:`save` or by :class:`BodySizeModel` (one output
        neuron; a ``body_size_model`` file of 0.x names it ``names[0]`` or ``"reach"``),
        strictly.

        The file must hold every field :meth:`save` writes and no other, each key once;
        ``v_th``, ``trials``, ``decision_params`` and ``plasticity`` one entry for each of
        its ``names`` and no other; the values as :meth:`BodySizeModel.load` checks them.

        Parameters
        ----------
        names : sequence of str, optional
            The neurons the caller expects; a file with other neurons (one more, one fewer,
            or in another order) is refused.

        Raises
        ------
        ValueError
            For a missing, corrupt or foreign file, invalid contents, or neurons other than
            ``names``, naming the file and what is wrong (``TypeError``, also a
            ``ValueError``, for a value of the wrong type).
        """
        want = None if names is None else list(_check_names(names, "MultiOutputModel.load.names"))
        state = cls._read(path, want)
        try:
            model = cls(state["names"], state["pb"], state["dec"], state["plast"], engine=engine)
        except ValueError as exc:  # e.g. neurons of different types
            raise type(exc)(f"{state['where']}: {exc}") from None
        model._restore(state)
        return model
