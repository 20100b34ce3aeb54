"""The engines: same decisions everywhere, the compiled build cache, early stopping."""

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cx_bodysize import engine
from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.engine import batching, compiled, select
from cx_bodysize.model import DEFAULT_PB_PARAMS, BodySizeModel
from cx_bodysize.output import DecisionNeuron
from cx_bodysize.pb import ParallaxNetwork

needs_compiler = pytest.mark.skipif(
    not select.compiler_available(), reason="no C++ compiler or make"
)


@pytest.fixture(scope="module")
def grid():
    a, b, k = accuracy_grid(AccuracyConfig(n=240), seed=0)
    return a, b, k


@pytest.fixture(scope="module")
def runs(grid):
    """The accuracy grid with the decision neuron at three thresholds, on each engine."""
    a, b, _ = grid
    v = np.repeat([0.0, 2.0, 4.0], a.size)
    aa, bb = np.tile(a, 3), np.tile(b, 3)
    out = {}
    for name in ("standalone", "cython", "numpy"):
        if name == "standalone" and not select.compiler_available():
            continue
        net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine=name, readout=DecisionNeuron())
        out[name] = net.run_batch(aa, bb, v_th=v)
    return out


@needs_compiler
@pytest.mark.parametrize("other", ["cython", "numpy"])
def test_engines_agree_on_the_accuracy_grid(runs, other):
    ref, r = runs["standalone"], runs[other]
    same = ref.winner == r.winner
    assert same.mean() >= 0.99
    assert np.all(np.abs(ref.winner - r.winner)[~same] <= 1)
    assert np.mean(ref.readout["fired"] == r.readout["fired"]) >= 0.99


@needs_compiler
def test_compiled_state_updates_compute_in_single_precision():
    """The float32 builds' Euler steps are float arithmetic: ``dt``, namespace constants,
    literals and integer powers in float (no promotion to double), while the scalar code
    keeps ``t`` in double (codegen.single_precision_generator)."""
    net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine="standalone", readout=DecisionNeuron())
    folder = net._network(1).path / "code_objects"

    def vector_line(group, var):
        code = (folder / f"{group}_stateupdater_codeobject.cpp").read_text()
        loop = code[code.index("for(int _idx=0") :]
        return code, next(x for x in loop.splitlines() if f"const float _{var} =" in x)

    code, v2 = vector_line("pb_layer2", "v")
    assert "((float)dt)" in v2 and "_brian_pow(v, 2.0f)" in v2, v2
    code, v1 = vector_line("pb_layer1", "v")
    assert "((float)input_scale)" in v1 and "(1.0f - spiked)" in v1, v1
    assert "const double t = " in code  # the afferents' time courses stay in double
    _, vd = vector_line("decision", "v")
    assert "((float)g_A)" in vd, vd
    for line in (v1, v2, vd):
        assert "double" not in line and "(float)t)" not in line


def test_decoding_is_accurate_on_every_engine(runs, grid):
    k = np.tile(grid[2], 3)
    for name, r in runs.items():
        assert np.mean(np.abs(r.k - k) <= 0.1) >= 0.99, name


def test_decisions_fire_fewer_as_v_th_grows(runs):
    for r in runs.values():
        fired = r.readout["fired"].reshape(3, -1).sum(axis=1)
        assert fired[0] > fired[1] > fired[2]


@pytest.mark.parametrize("name", ["standalone", "cython"])
def test_stop_early_keeps_the_decision_and_ends_the_run(name, grid):
    if name == "standalone" and not select.compiler_available():
        pytest.skip("no C++ compiler")
    a, b, _ = grid
    net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine=name, readout=DecisionNeuron())
    for i in (3, 60, 200):
        for v_th in (0.0, 3.0):
            full = net.estimate(a[i], b[i], v_th=v_th, stop_early=False)
            short = net.estimate(a[i], b[i], v_th=v_th, stop_early=True)
            assert short.winner == full.winner
            assert short.readout["fired"][0] == full.readout["fired"][0]
            if full.readout["fired"][0]:
                first = full.readout["first_spike_ms"][0]
                assert short.readout["first_spike_ms"][0] == pytest.approx(first)
                # Nothing is recorded more than a millisecond after the deciding spike.
                assert short.layer1_spikes[1].max(initial=0) <= first + 1.0
                assert short.readout["n_spikes"][0] <= full.readout["n_spikes"][0]
            else:
                assert short.readout["n_spikes"][0] == 0


def test_model_decisions_stop_early_by_default_and_can_record_the_window():
    model = BodySizeModel(seed=0)
    assert model.stop_early is True
    d = model.decide(0.9, 1.4, explore=False)
    full = model.decide(0.9, 1.4, explore=False, stop_early=False)
    assert d.fired and full.fired
    assert d.output_spikes.size == 1 < full.output_spikes.size
    with pytest.raises(ValueError, match="stop_early"):
        BodySizeModel(stop_early="yes")


def test_engine_names_are_checked(monkeypatch):
    with pytest.raises(ValueError, match="engine must be one of"):
        engine.resolve_engine("fast")
    monkeypatch.setenv("CX_BODYSIZE_ENGINE", "gpu")
    with pytest.raises(ValueError, match="CX_BODYSIZE_ENGINE"):
        engine.default_engine()


def test_standalone_without_a_compiler_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(select, "missing_tools", lambda: ["make"])
    monkeypatch.setattr(select, "compiler_available", lambda: False)
    with pytest.raises(ValueError, match="make"):
        engine.resolve_engine("standalone")
    assert engine.resolve_engine("auto") in ("cython", "numpy")
    assert engine.runtime_engine("runtime") in ("cython", "numpy")


def test_eb_and_fb_run_on_the_runtime_under_any_setting():
    assert engine.runtime_engine("standalone") in ("cython", "numpy")
    assert engine.codeobj_class("standalone") is engine.codeobj_class("runtime")


def test_cli_engine_choices_match_the_engine_module():
    from cx_bodysize.cli import build_parser

    action = next(a for a in build_parser()._actions if a.dest == "engine")
    assert tuple(action.choices) == engine.engine_names()


@pytest.mark.parametrize("total", [1, 2, 15, 16, 17, 63, 64, 255, 1000, 4096, 4097, 10000, 100000])
def test_chunk_plans_cover_the_batch_with_little_padding(total):
    plan = batching.plan_chunks(total)
    assert all(s in batching.SIZES for s in plan)
    assert sum(plan) >= total
    assert sum(plan[:-1]) < total  # only the last chunk is padded
    assert plan == sorted(plan, reverse=True)
    # No worse than the two obvious plans: all in chunks of 16, or one padded chunk.
    sixteen = [16] * -(-total // 16)
    one = [min([s for s in batching.SIZES if s >= total], default=None) or 0]
    assert batching.chunk_cost(plan) <= batching.chunk_cost(sixteen)
    if one[0]:
        assert batching.chunk_cost(plan) <= batching.chunk_cost(one)


def test_chunk_plan_rejects_bad_totals():
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="total"):
            batching.plan_chunks(bad)


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "c"))
    assert compiled.cache_dir() == tmp_path / "c" / "standalone"
    monkeypatch.delenv("CX_BODYSIZE_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert compiled.cache_dir() == tmp_path / "x" / "cx_bodysize" / "standalone"


@pytest.mark.slow
@needs_compiler
def test_a_build_is_reused_across_processes_and_survives_a_broken_folder(tmp_path, monkeypatch):
    """Two processes asking for one new build at once: one build, the same answers."""
    script = textwrap.dedent("""
        import json, sys
        from cx_bodysize.pb import ParallaxNetwork, ParallaxParams
        net = ParallaxNetwork(ParallaxParams(n=20, gain_step=0.2), engine="standalone")
        r = net.run_batch([0.5, 0.7, 0.9], [0.7, 0.9, 1.2])
        print(json.dumps([int(w) for w in r.winner]))
    """)
    env = dict(os.environ, CX_BODYSIZE_CACHE_DIR=str(tmp_path))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    winners = [json.loads(out) for out, _ in outs]
    assert winners[0] == winners[1]
    builds = [d for d in (tmp_path / "standalone").iterdir() if d.is_dir()]
    assert len(builds) == 1 and (builds[0] / "manifest.json").is_file()
    # A folder without its manifest (an interrupted copy, say) is rebuilt, not used.
    (builds[0] / "manifest.json").unlink()
    third = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600
    )
    assert third.returncode == 0, third.stderr
    assert json.loads(third.stdout) == winners[0]
    assert (builds[0] / "manifest.json").is_file()
    # In this process: the cached build is loaded; cleared under a live network, it is rebuilt.
    from cx_bodysize.pb import ParallaxParams

    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path))
    net = ParallaxNetwork(ParallaxParams(n=20, gain_step=0.2), engine="standalone")
    args = ([0.5, 0.7, 0.9], [0.7, 0.9, 1.2])
    assert [int(w) for w in net.run_batch(*args).winner] == winners[0]
    assert compiled.clear_cache() == 1
    assert [int(w) for w in net.run_batch(*args).winner] == winners[0]


def test_v_th_must_be_finite_on_every_engine():
    for name in ("standalone", "numpy"):
        if name == "standalone" and not select.compiler_available():
            continue
        net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine=name, readout=DecisionNeuron())
        with pytest.raises(ValueError, match="v_th"):
            net.estimate(0.7, 0.9, v_th=math.inf)


def test_deprecated_standalone_names_warn_and_forward():
    from cx_bodysize import standalone

    with pytest.warns(DeprecationWarning, match="engine.batching"):
        assert standalone.plan_chunks is batching.plan_chunks


def test_the_runtime_runner_refuses_a_standalone_session_device():
    import brian2 as b2

    from cx_bodysize.engine.runtime import check_runtime_device

    b2.set_device("cpp_standalone", build_on_run=False)
    try:
        with pytest.raises(RuntimeError, match="set_device"):
            check_runtime_device()
    finally:
        b2.set_device("runtime")
