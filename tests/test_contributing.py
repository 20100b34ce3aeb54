"""The three extension points of docs/contributing.md, each shown by adding a small one.

* a circuit: a builder in a module of its own, run by the engine on the runtime and, as a
  compiled network, with no edit of the engine;
* an engine: a runner factory registered by name, used by the PB network unchanged;
* an experiment: a subclass of Experiment registered by name, run from the command line.
"""

from __future__ import annotations

import json
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest

from cx_bodysize import engine, experiment
from cx_bodysize.engine import select
from cx_bodysize.engine.runtime import RuntimeRunner

CIRCUIT = textwrap.dedent('''
    """A toy circuit: n class-2 neurons, each driven by its own constant current I."""
    import brian2 as b2

    from cx_bodysize.engine import Built
    from cx_bodysize.neurons import make_izhikevich_group


    def build(spec, codeobj_class):
        n = int(spec["n"]) * int(spec["batch"])
        clock = b2.Clock(0.1 * b2.ms, name="toy_clock")
        group = make_izhikevich_group(n, "class_2", clock=clock, codeobj_class=codeobj_class, name="toy")
        monitor = b2.SpikeMonitor(group, codeobj_class=codeobj_class, name="toy_spikes")
        net = b2.Network(group, monitor)
        return Built(net, spec["duration_ms"] * b2.ms, {"drive": (group, "I")}, {"spikes": monitor})
''')


@pytest.fixture
def toy_module(tmp_path, monkeypatch):
    (tmp_path / "toy_circuit.py").write_text(CIRCUIT)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # the compiled build's child imports it too
    return "toy_circuit:build"


def _rates(spikes, n, duration_ms):
    i, _ = spikes["spikes"]
    return np.bincount(i, minlength=n) / (duration_ms * 1e-3)


def test_a_new_circuit_runs_on_the_runtime(toy_module):
    spec = {"n": 4, "batch": 1, "duration_ms": 300.0}
    runner = engine.runner(toy_module, spec, "numpy")
    drive = np.array([0.0, 0.5, 2.0, 8.0])  # mV/ms (= V/s) over the class-2 bias
    rates = _rates(runner.run({"drive": drive}), 4, 300.0)
    assert rates[0] == 0 and rates[1] == 0  # below threshold
    assert 0 < rates[2] < rates[3]  # class 2: fires, faster for more drive


@pytest.mark.slow
@pytest.mark.skipif(not select.compiler_available(), reason="no C++ compiler")
def test_the_same_circuit_is_compiled_without_an_edit_of_the_engine(
    toy_module, tmp_path, monkeypatch
):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    spec = {"n": 4, "batch": 1, "duration_ms": 300.0}
    drive = np.array([0.0, 0.5, 2.0, 8.0])
    compiled = engine.runner(toy_module, spec, "standalone")
    assert type(compiled).__name__ == "CompiledRunner"
    runtime = engine.runner(toy_module, spec, "numpy")
    assert np.array_equal(
        _rates(compiled.run({"drive": drive}), 4, 300.0),
        _rates(runtime.run({"drive": drive}), 4, 300.0),
    )


def _counted(runner, runs: list, batch: int):
    """``runner``, each of its runs appending ``batch`` to ``runs``."""
    original = runner.run

    def run(*args, **kwargs):
        runs.append(batch)
        return original(*args, **kwargs)

    runner.run = run
    return runner


def test_a_new_engine_is_one_registered_factory(pb_net):
    runs = []

    def counting(builder, spec):
        runner = RuntimeRunner(builder, spec, engine.codeobj_class("numpy"))
        return _counted(runner, runs, spec["batch"])

    engine.register_engine("counting_test", counting)
    try:
        from cx_bodysize.pb import ParallaxNetwork

        net = ParallaxNetwork(pb_net.params, engine="counting_test")
        alphas, betas = [0.5, 0.6, 0.7], [0.7, 0.75, 0.8]
        assert np.array_equal(
            net.run_batch(alphas, betas).winner,
            ParallaxNetwork(pb_net.params, engine="numpy").run_batch(alphas, betas).winner,
        )
        assert runs == [3]
        assert "counting_test" in engine.engine_names()
    finally:
        select.ALL_ENGINES.pop("counting_test", None)
    with pytest.raises(ValueError, match="new identifier"):
        engine.register_engine("numpy", counting)


def test_a_new_engine_is_an_engine_subclass_with_its_own_chunk_plan(pb_net):
    """An `Engine` subclass added to the registry decides how a batch is cut: a network on it
    runs the chunks its ``plan`` gives (each a runtime run), with the runtime's decisions.
    Catches a network that plans its batches by the engine's name instead of asking it."""
    from cx_bodysize.engine import registry, select
    from cx_bodysize.pb import ParallaxNetwork

    runs = []

    class Pairs(registry.RuntimeEngine):
        def plan(self, total, max_chunk):
            return [2] * (-(-total // 2))

        def runner(self, builder, spec):
            return _counted(super().runner(builder, spec), runs, spec["batch"])

    engine_obj = Pairs("numpy")
    engine_obj.name = "pairs_test"
    engine.add_engine(engine_obj)
    try:
        assert engine.get_engine("pairs_test") is engine_obj
        net = ParallaxNetwork(pb_net.params, engine="pairs_test")
        alphas, betas = [0.5, 0.6, 0.7, 0.55, 0.65], [0.7, 0.75, 0.8, 0.9, 1.0]
        assert np.array_equal(
            net.run_batch(alphas, betas).winner,
            ParallaxNetwork(pb_net.params, engine="numpy").run_batch(alphas, betas).winner,
        )
        assert runs == [2, 2, 2]
        assert "pairs_test" in engine.engine_names()
    finally:
        select.ALL_ENGINES.pop("pairs_test", None)
    with pytest.raises(ValueError, match="new identifier"):
        engine.add_engine(registry.RuntimeEngine("numpy"))


def test_a_new_experiment_is_a_subclass_and_a_registration(tmp_path, capsys):
    from cx_bodysize.neurons import current_clamp, published_protocol
    from cx_bodysize.validation import Validated, param

    @dataclass(frozen=True)
    class ClampConfig(Validated):
        """Config of the current-clamp experiment.

        Attributes
        ----------
        duration_ms : float, ms
            Length of the recording.
        """

        duration_ms: float = param(300.0, gt=0)

    class Clamp(experiment.Experiment):
        """Izhikevich (2004) Fig. 1H: a class-2 neuron under its published ramp."""

        name = "clamp_test"
        config_type = ClampConfig
        title = "a class-2 neuron under the ramp of Izhikevich 2004, Fig. 1H"

        def run(self, config, seed, ctx):
            spikes = current_clamp("class_2", published_protocol("class_2"), config.duration_ms)
            table = ctx.table("spikes", ("t_ms",))
            table.extend({"t_ms": t} for t in spikes)
            return experiment.Result(
                {"first_spike_ms": float(spikes[0]), "n_spikes": int(spikes.size)}
            )

    experiment.register(Clamp(), replace=True)
    from cx_bodysize.cli import main

    assert main(["clamp_test", "--set", "duration_ms=300", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["kind"] == "clamp_test"
    assert summary["first_spike_ms"] == pytest.approx(105.0, abs=1.0)  # docs/model.md: 105.0 ms
    assert summary["rows"] == {"spikes": summary["n_spikes"]}
