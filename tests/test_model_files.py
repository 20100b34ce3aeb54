"""Strict model files: what BodySizeModel and MultiOutputModel save, and what they load.

Every file the package writes loads again and continues bit for bit; a damaged or edited
file is refused in one line naming the file, the field and the value. No network is built
here: loading a model does not run it.
"""

from __future__ import annotations

import copy
import json
import os
import re

import numpy as np
import pytest

from cx_bodysize.cli import main
from cx_bodysize.io import write_json
from cx_bodysize.model import BodySizeModel, MultiOutputModel
from cx_bodysize.output import DecisionParams
from cx_bodysize.plasticity import PlasticityParams
from cx_bodysize.validation import to_dict


def _single_model():
    model = BodySizeModel(
        plasticity=PlasticityParams(delta_v_th=0.2, v_th_init=1.0), seed=3, engine="numpy"
    )
    model.v_th, model.trials = 1.7, 12
    model.rng.random()
    return model


def _write_0x(model, path):
    """``model`` as a ``body_size_model`` file, the format of 0.x (scalar fields), which
    both classes still read."""
    data = {
        "v_th": model.v_th,
        "trials": model.trials,
        "pb_params": to_dict(model.pb_params),
        "decision_params": to_dict(model.decision_params),
        "plasticity": to_dict(model.plasticity),
        "rng_state": model.rng.bit_generator.state,
    }
    return write_json(path, data, kind="body_size_model")


def _single(tmp_path, name="model.json"):
    """A one-neuron model and its file in the 0.x format: the strictness checks below read
    that format (the one format both classes save now is checked with ``_multi``)."""
    model = _single_model()
    return model, _write_0x(model, tmp_path / name)


def _multi(tmp_path, names=("steps0", "steps1"), name="multi.json"):
    model = MultiOutputModel(
        names,
        decision_params={n: DecisionParams(g_D=4.0 + i) for i, n in enumerate(names)},
        seed=4,
        engine="numpy",
    )
    model.v_th = {n: 0.5 * i for i, n in enumerate(names)}
    model.trials = {n: 3 * i for i, n in enumerate(names)}
    model.rng.random()
    return model, model.save(tmp_path / name)


def _edit(path, change):
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))
    return path


def _error(path):
    """The one message of a refused file; it names the file."""
    return re.escape(repr(str(path)))


# -- every file the package writes loads again --------------------------------------------------
def test_a_saved_model_loads_and_goes_on_bit_for_bit(tmp_path):
    model, path = _single(tmp_path)
    back = BodySizeModel.load(path)
    assert (back.v_th, back.trials) == (1.7, 12)
    assert (back.pb_params, back.decision_params, back.plasticity) == (
        model.pb_params,
        model.decision_params,
        model.plasticity,
    )
    assert back.rng.random(5).tolist() == model.rng.random(5).tolist()
    # A fresh model (OS-seeded) and a reloaded one save files that load again.
    BodySizeModel.load(BodySizeModel().save(tmp_path / "fresh.json"))
    BodySizeModel.load(back.save(tmp_path / "again.json"))


def _shipped_names():
    """The output neurons robot_bridge's experiments make (gap_robot, plan, their tests)."""
    from robot_bridge.experiments.gap_robot import PASSABLE
    from robot_bridge.experiments.plan import neuron_names

    return [(PASSABLE,), neuron_names(0), neuron_names(4), ("steps0", "steps1"), ("a", "b")]


@pytest.mark.parametrize("which", range(5))
def test_every_multi_output_model_the_package_makes_loads_again(tmp_path, which):
    names = _shipped_names()[which]
    model, path = _multi(tmp_path, names)
    back = MultiOutputModel.load(path, names=names)
    assert back.names == tuple(names)
    assert back.v_th == model.v_th and back.trials == model.trials
    assert back.decision_params == model.decision_params
    assert back.rng.random(3).tolist() == model.rng.random(3).tolist()
    # v_th set in another order still round-trips (the neurons, not their order, count).
    model.v_th = dict(reversed(list(model.v_th.items())))
    assert MultiOutputModel.load(model.save(tmp_path / "rev.json")).v_th == model.v_th


def test_a_one_neuron_file_loads_as_a_multi_output_model(tmp_path):
    _, path = _single(tmp_path)
    assert MultiOutputModel.load(path).v_th == {"reach": 1.7}
    assert MultiOutputModel.load(path, names=("passable",)).trials == {"passable": 12}
    # Today's file names its neuron, so another name is refused.
    new = _single_model().save(tmp_path / "new.json")
    assert MultiOutputModel.load(new).v_th == {"reach": 1.7}
    with pytest.raises(ValueError, match=r"holds the output neurons \['reach'\], not"):
        MultiOutputModel.load(new, names=("passable",))


def test_one_save_format_for_both_models(tmp_path):
    """A BodySizeModel saves the file a one-neuron MultiOutputModel saves, byte for byte,
    and each class loads the other's file to the same state."""
    one = _single_model()
    multi = MultiOutputModel(
        ("reach",), one.pb_params, one.decision_params, one.plasticity, engine="numpy"
    )
    multi.v_th, multi.trials = {"reach": one.v_th}, {"reach": one.trials}
    multi.rng.bit_generator.state = one.rng.bit_generator.state
    a = one.save(tmp_path / "one.json").read_bytes()
    b = multi.save(tmp_path / "multi.json").read_bytes()
    assert a == b and json.loads(a)["kind"] == "multi_output_model"
    back = BodySizeModel.load(tmp_path / "multi.json")
    assert (back.v_th, back.trials, back.plasticity) == (1.7, 12, one.plasticity)
    assert back.rng.random(3).tolist() == one.copy().rng.random(3).tolist()
    # A BodySizeModel keeps a loaded neuron's name, and saves it again.
    named = MultiOutputModel(["passable"], engine="numpy")
    named.v_th["passable"] = 0.4
    kept = BodySizeModel.load(named.save(tmp_path / "passable.json"))
    assert kept.names == ("passable",) and kept.v_th == 0.4
    assert json.loads(kept.save(tmp_path / "again.json").read_text())["names"] == ["passable"]


def test_a_body_size_model_refuses_a_file_of_several_neurons(tmp_path):
    _, path = _multi(tmp_path)
    with pytest.raises(ValueError, match=_error(path) + r" holds the output neurons "):
        BodySizeModel.load(path)


# -- a model whose file could not be loaded is never written -------------------------------------
@pytest.mark.parametrize(
    "change, match",
    [
        (
            lambda m: setattr(m, "v_th", 2000.0),
            r"BodySizeModel.v_th must be a finite number \(mV\) in \[-1000, 1000\], got 2000.0",
        ),
        (
            lambda m: setattr(m, "trials", 10**30),
            r"BodySizeModel.trials must be an integer in \[0, 1_000_000_000_000\], got 10{30}",
        ),
        (
            lambda m: setattr(m, "trials", 1.5),
            r"BodySizeModel.trials must be an integer >= 0, got 1.5",
        ),
        (
            lambda m: setattr(m, "rng", np.random.Generator(np.random.MT19937(0))),
            r"BodySizeModel.rng_state.bit_generator must be 'PCG64' \(the generator a model "
            r"file holds\), got 'MT19937'",
        ),
    ],
)
def test_a_state_that_could_not_be_loaded_is_not_saved(tmp_path, change, match):
    model = BodySizeModel(engine="numpy")
    change(model)
    with pytest.raises(ValueError, match=r"^cannot save BodySizeModel\(.*\): " + match):
        model.save(tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()


def test_a_multi_output_state_that_could_not_be_loaded_is_not_saved(tmp_path):
    model = MultiOutputModel(("a", "b"), engine="numpy")
    model.v_th["b"] = -1e308
    with pytest.raises(ValueError, match=r"MultiOutputModel.v_th\['b'\] must be a finite number"):
        model.save(tmp_path / "m.json")
    model.v_th = {"a": 0.0}
    with pytest.raises(ValueError, match=r"MultiOutputModel.v_th must be a dict with one entry"):
        model.save(tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()


# -- the schema: every field, no other -----------------------------------------------------------
@pytest.mark.parametrize(
    "change, match",
    [
        (lambda d: d["pb_params"].pop("n"), r": missing key 'pb_params.n' for ParallaxParams"),
        (
            lambda d: d["decision_params"]["neuron"].pop("bias"),
            r": missing key 'decision_params.neuron.bias' for IzhikevichParams",
        ),
        (
            lambda d: d["plasticity"].pop("delta_v_th"),
            r": missing key 'plasticity.delta_v_th' for PlasticityParams",
        ),
        (lambda d: d.pop("rng_state"), r" lacks the field 'rng_state'$"),
        (lambda d: d.pop("trials"), r" lacks the field 'trials'$"),
        (
            lambda d: d.update(note="hand edited"),
            r" has the unknown field 'note'; a body_size_model file has the fields schema, ",
        ),
        (
            lambda d: d["pb_params"].update(N=90),
            r": unknown key 'pb_params.N' for ParallaxParams",
        ),
        (lambda d: d.update(schema=True), r" has schema True; this version reads schema 1$"),
        (lambda d: d.update(kind="multi_output_model"), r" lacks the field 'names'"),
        (lambda d: d.update(kind="parallax"), r" holds a 'parallax', not a 'multi_output_model'"),
    ],
)
def test_a_file_missing_a_field_or_with_an_unknown_one_is_refused(tmp_path, change, match):
    _, path = _single(tmp_path)
    _edit(path, change)
    with pytest.raises(ValueError, match=_error(path) + match):
        BodySizeModel.load(path)


def test_a_key_given_twice_is_refused_at_any_depth(tmp_path):
    _, path = _single(tmp_path)
    text = path.read_text()
    path.write_text(text.replace('"v_th": 1.7,', '"v_th": 1.7, "v_th": -0.2,', 1))
    with pytest.raises(ValueError, match=_error(path) + r" gives the key 'v_th' twice"):
        BodySizeModel.load(path)
    path.write_text(text.replace('"n": 90,', '"n": 90, "n": 45,', 1))
    with pytest.raises(ValueError, match=_error(path) + r" gives the key 'n' twice"):
        BodySizeModel.load(path)


# -- plausible values ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change, match",
    [
        (
            lambda d: d.update(trials=10**30),
            r": BodySizeModel.trials must be an integer in \[0, 1_000_000_000_000\], "
            r"got 1000000000000000000000000000000$",
        ),
        (lambda d: d.update(trials=-1), r": BodySizeModel.trials must be an integer in"),
        (lambda d: d.update(trials=True), r": BodySizeModel.trials must be an integer >= 0"),
        (
            lambda d: d.update(v_th=1e308),
            r": BodySizeModel.v_th must be a finite number \(mV\) in \[-1000, 1000\], got 1e\+308",
        ),
        (lambda d: d.update(v_th=10**400), r": BodySizeModel.v_th must be a finite number"),
        (lambda d: d.update(v_th="high"), r": BodySizeModel.v_th must be a finite number"),
        (
            lambda d: d["plasticity"].update(v_th_init=1e308),
            r": PlasticityParams.v_th_init must be >= -1000.0 and <= 1000.0, got 1e\+308 "
            r"\(key plasticity.v_th_init\)",
        ),
        (
            lambda d: d["decision_params"].update(g_D=1e300),
            r": DecisionParams.g_D must be > 0 and <= 1000.0, got 1e\+300",
        ),
    ],
)
def test_implausible_values_in_a_file_are_refused(tmp_path, change, match):
    _, path = _single(tmp_path)
    _edit(path, change)
    with pytest.raises(ValueError, match=_error(path) + match):
        BodySizeModel.load(path)


def _rng(change):
    def edit(d):
        change(d["rng_state"])

    return edit


@pytest.mark.parametrize(
    "change, match",
    [
        (
            _rng(lambda s: s["state"].update(state=2**200)),
            r"rng_state.state.state must be an integer in \[0, 2\*\*128\), got 16069",
        ),
        (
            _rng(lambda s: s["state"].update(inc=-1)),
            r"rng_state.state.inc must be an integer in \[0, 2\*\*128\), got -1$",
        ),
        (
            _rng(lambda s: s["state"].update(inc=4)),
            r"rng_state.state.inc must be odd \(every PCG64 increment is\), got 4$",
        ),
        (
            _rng(lambda s: s.update(uinteger=2**40)),
            r"rng_state.uinteger must be an integer in \[0, 2\*\*32\), got 1099511627776$",
        ),
        (
            _rng(lambda s: s.update(has_uint32=7)),
            r"rng_state.has_uint32 must be the integer 0 or 1, got 7$",
        ),
        (_rng(lambda s: s.update(bit_generator="MT19937")), r"rng_state.bit_generator must be"),
        (_rng(lambda s: s.pop("uinteger")), r"rng_state must be a table of bit_generator, "),
        (lambda d: d.update(rng_state=[1, 2]), r"rng_state must be a table of bit_generator, "),
        (_rng(lambda s: s.update(state="x")), r"rng_state.state must be a table of inc, state"),
    ],
)
def test_a_bad_rng_state_is_one_clear_error(tmp_path, change, match):
    _, path = _single(tmp_path)
    _edit(path, change)
    with pytest.raises(ValueError, match=_error(path) + r": BodySizeModel\." + match):
        BodySizeModel.load(path)


def test_catch_init_model_with_a_bad_rng_state_fails_in_one_line(tmp_path, capsys):
    _, path = _single(tmp_path)
    _edit(path, _rng(lambda s: s["state"].update(state=2**200)))
    out = tmp_path / "out"
    assert main(["catch", "--set", f"init_model={path}", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert repr(str(path)) in err[0] and "rng_state.state.state must be an integer" in err[0]
    assert "Traceback" not in err[0] and "OverflowError" not in err[0]
    assert not (out / "trials.csv").exists()


# -- the file itself -----------------------------------------------------------------------------
def test_a_file_that_is_not_utf8_json_or_regular_is_named(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes(b'{"schema": 1, "kind": "body_size_model", "note": "caf\xe9"}')
    with pytest.raises(
        ValueError, match=_error(path) + r" is not UTF-8 text \(byte 0xe9 at offset 53\)$"
    ):
        BodySizeModel.load(path)
    nan = tmp_path / "nan.json"
    _, good = _single(tmp_path)
    nan.write_text(good.read_text().replace('"v_th": 1.7', '"v_th": NaN'))
    with pytest.raises(ValueError, match=_error(nan) + r" holds NaN, which is not a JSON number"):
        BodySizeModel.load(nan)
    folder = tmp_path / "folder.json"
    folder.mkdir()
    with pytest.raises(ValueError, match="cannot read " + _error(folder) + ": it is not a regular"):
        BodySizeModel.load(folder)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)  # read, it would wait for a writer forever
    with pytest.raises(ValueError, match="cannot read " + _error(fifo) + ": it is not a regular"):
        MultiOutputModel.load(fifo)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=_error(deep) + r" is not valid JSON"):
        BodySizeModel.load(deep)


def test_a_huge_file_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.json"
    with open(path, "wb") as fh:
        fh.truncate(17 * 2**20)  # sparse: no 17 MB written
    with pytest.raises(
        ValueError, match=_error(path) + r" is 17_825_792 bytes; a model file is at most 16_777_216"
    ):
        BodySizeModel.load(path)


# -- multi-output files: exactly the neurons asked for -------------------------------------------
def _add_neuron(d):
    for key in ("v_th", "trials", "decision_params", "plasticity"):
        d[key]["steps2"] = copy.deepcopy(d[key]["steps1"])
    d["names"].append("steps2")


@pytest.mark.parametrize(
    "change, match",
    [
        (_add_neuron, r" holds the output neurons \['steps0', 'steps1', 'steps2'\], not "),
        (
            lambda d: d["v_th"].update(steps9=1.0),
            r": MultiOutputModel.v_th must name exactly the output neurons \['steps0', "
            r"'steps1'\], got \['steps0', 'steps1', 'steps9'\] \(the extra neuron 'steps9'\)",
        ),
        (
            lambda d: d["plasticity"].pop("steps1"),
            r": MultiOutputModel.plasticity must name exactly the output neurons .* "
            r"\(no 'steps1'\)",
        ),
        (lambda d: d.update(names=["steps0", "../x"]), r": MultiOutputModel.names must hold Py"),
        (
            lambda d: d["trials"].update(steps1=10**30),
            r": MultiOutputModel.trials\['steps1'\] must be an integer in",
        ),
        (
            lambda d: d["decision_params"]["steps1"].pop("g_A"),
            r": missing key 'decision_params.steps1.g_A' for DecisionParams",
        ),
        (lambda d: d.pop("names"), r" lacks the field 'names'$"),
        (
            lambda d: d["decision_params"]["steps1"]["neuron"].update(a=0.02),
            r": every output neuron must have the same neuron type",
        ),
        (
            _rng(lambda s: s["state"].update(state=-5)),
            r": MultiOutputModel.rng_state.state.state must be an integer",
        ),
    ],
)
def test_a_multi_output_file_with_other_neurons_or_bad_values_is_refused(tmp_path, change, match):
    _, path = _multi(tmp_path)
    _edit(path, change)
    with pytest.raises(ValueError, match=_error(path) + match):
        MultiOutputModel.load(path, names=("steps0", "steps1"))


def test_the_names_asked_for_are_checked_before_the_file_is_read(tmp_path):
    with pytest.raises(TypeError, match=r"MultiOutputModel.load.names must be a sequence"):
        MultiOutputModel.load(tmp_path / "absent.json", names="steps0")
    _, path = _multi(tmp_path)
    with pytest.raises(ValueError, match=_error(path) + r" holds the output neurons"):
        MultiOutputModel.load(path, names=("steps1", "steps0"))  # another order
    with pytest.raises(ValueError, match=_error(path) + r" holds the output neurons"):
        MultiOutputModel.load(path, names=("steps0",))  # one fewer
