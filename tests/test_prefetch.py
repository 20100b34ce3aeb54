"""Background builds (CompiledRunner.prefetch): the sizes a first estimate will need next
are built while it goes on, and give the same answers."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from cx_bodysize.engine import build, compiled, scheduler, select
from cx_bodysize.engine.scheduler import BatchScheduler
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

pytestmark = pytest.mark.skipif(not select.compiler_available(), reason="no C++ compiler or make")
SMALL = ParallaxParams(n=8, gain_step=0.5)


def _batch_sizes() -> list[int]:
    return sorted(
        compiled._read_manifest(b / "manifest.json")["spec"]["batch"]
        for b in compiled._builds(compiled.cache_dir())
    )


@pytest.fixture
def new_machine(tmp_path, monkeypatch):
    """An empty build cache, background builds on, no demand counted yet."""
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "1")
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})
    monkeypatch.setattr(build, "_PREFETCH_FAILED", set())
    monkeypatch.setattr(scheduler, "DEMAND", collections.Counter())
    yield
    compiled.wait_for_prefetch(timeout=600)
    compiled.CompiledRunner.close_all()


def test_a_small_first_batch_builds_only_the_single_estimate_network(new_machine):
    net = ParallaxNetwork(SMALL, engine="standalone")
    a, b = [0.5, 0.7, 0.9] * 10, [0.7, 0.9, 1.2] * 10  # 30 estimates: chunks of 16
    winners = net.run_batch(a, b).winner
    assert compiled.builds_made() >= 1 and _batch_sizes() == [1]
    assert not any(t.is_alive() for t in build._PREFETCH_THREADS)
    net.estimate(0.6, 0.9)
    assert _batch_sizes() == [1]  # a single estimate starts no builds either
    reference = ParallaxNetwork(SMALL, engine="numpy").run_batch(a, b).winner
    assert np.array_equal(winners, reference)


def test_prefetch_is_off_when_asked(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "0")
    spec = {"params": {"n": 8}, "batch": 16}
    assert compiled.CompiledRunner.prefetch("cx_bodysize.pb:build_network", spec) is False


def _same_batches(x, y) -> None:
    """Two ParallaxBatch results equal bit for bit (NaN where NaN), readout included."""
    for name in ("k", "winner", "n_winners", "winner_time_ms"):
        np.testing.assert_array_equal(getattr(x, name), getattr(y, name), err_msg=name)
    assert sorted(x.readout) == sorted(y.readout)
    for key, v in x.readout.items():
        w = y.readout[key]
        assert np.shape(v) == np.shape(w), key
        if np.asarray(v).dtype == object:
            for p, q in zip(np.ravel(v), np.ravel(w), strict=True):
                assert (p is None and q is None) or np.array_equal(p, q), key
        else:
            np.testing.assert_array_equal(v, w, err_msg=key)


@pytest.mark.parametrize("readout", ["none", "decision", "outputs"])
def test_a_chunk_run_as_single_estimates_gives_the_chunks_results(readout, monkeypatch):
    """The path a new machine's first batches take while their chunk sizes build: every
    case alone on the single-estimate build, renumbered as the chunk's copies."""
    from cx_bodysize.output import DecisionNeuron, OutputNeurons

    made = {"none": None, "decision": DecisionNeuron(), "outputs": OutputNeurons(["a", "b"])}
    net = ParallaxNetwork(SMALL, engine="standalone", readout=made[readout])
    rng = np.random.default_rng(7)
    a = rng.uniform(0.3, 1.2, 300)  # chunks of 256, 16, 16, 16
    b = a + rng.uniform(0.05, 0.8, 300)
    kw = {}
    if readout == "decision":
        kw = {"v_th": rng.uniform(0.0, 6.0, 300)}
    elif readout == "outputs":
        kw = {"v_th": rng.uniform(0.0, 6.0, (300, 2))}
    with monkeypatch.context() as m:  # the chunks on their builds (built now if need be)
        m.setattr(scheduler, "BUILD_AFTER_ESTIMATES", 0)
        m.setattr(BatchScheduler, "as_singles", None)
        chunked = net.run_batch(a, b, **kw)
    net.estimate(0.6, 0.9, **({"v_th": 1.0} if readout != "none" else {}))  # batch 1 built
    monkeypatch.setattr(BatchScheduler, "built_chunks", lambda self, size: None)
    monkeypatch.setattr(scheduler, "DEMAND", collections.Counter())
    singles = net.run_batch(a, b, **kw)
    _same_batches(chunked, singles)
    if readout != "none":
        assert np.any(singles.readout["fired"]) and not np.all(singles.readout["fired"])


def test_chunks_build_in_the_background_once_asked_for_enough(new_machine, monkeypatch):
    """Past BUILD_AFTER_ESTIMATES a chunk size is built in the background; its chunks run
    one by one meanwhile, with the same results, and on the build once it is there."""
    import threading

    from cx_bodysize.output import DecisionNeuron

    go = threading.Event()
    real = build._prefetch_one

    def held(key, request):  # the background builds wait until the test lets them go
        go.wait(600)
        real(key, request)

    monkeypatch.setattr(build, "_prefetch_one", held)
    monkeypatch.setattr(scheduler, "BUILD_AFTER_ESTIMATES", 50)
    net = ParallaxNetwork(SMALL, engine="standalone", readout=DecisionNeuron())
    a, b = [0.5, 0.7, 0.9] * 10, [0.7, 0.9, 1.2] * 10  # 30 estimates: chunks of 16
    v = np.linspace(0.0, 6.0, 30)
    first = net.run_batch(a, b, v_th=v)  # 32 asked: below 50, nothing built in the background
    assert _batch_sizes() == [1] and not build._PREFETCHING
    before = compiled.builds_made()
    second = net.run_batch(a, b, v_th=v)  # 64 asked: the 16 builds; this batch does not wait
    assert compiled.builds_made() == before and build._PREFETCHING
    go.set()
    compiled.wait_for_prefetch(timeout=600)
    assert _batch_sizes() == [1, 16]
    parts = {b["batch"]: b["parts"] for b in compiled.cache_info()["builds"]}
    assert parts == {1: ["cx_bodysize.output:DecisionNeuron"], 16: parts[1]}
    monkeypatch.setattr(BatchScheduler, "as_singles", None)  # now only chunks may run
    third = net.run_batch(a, b, v_th=v)
    _same_batches(first, third)
    _same_batches(second, third)


def test_a_failed_background_build_is_built_in_the_foreground(new_machine, monkeypatch):
    def fails(key, request):
        build._PREFETCH_FAILED.add(key)
        build._PREFETCHING.discard(key)

    monkeypatch.setattr(build, "_prefetch_one", fails)
    monkeypatch.setattr(scheduler, "BUILD_AFTER_ESTIMATES", 1)
    net = ParallaxNetwork(SMALL, engine="standalone")
    net.estimate(0.6, 0.9)
    before = compiled.builds_made()
    a, b = [0.5, 0.7, 0.9] * 10, [0.7, 0.9, 1.2] * 10
    monkeypatch.setattr(BatchScheduler, "as_singles", None)  # no single estimates here
    winners = net.run_batch(a, b).winner
    assert compiled.builds_made() == before + 1  # the chunks of 16, built in the foreground
    assert np.array_equal(winners, ParallaxNetwork(SMALL, engine="numpy").run_batch(a, b).winner)


_ENDS_EARLY = """
from cx_bodysize.engine import build, scheduler
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

scheduler.BUILD_AFTER_ESTIMATES = 1
net = ParallaxNetwork(ParallaxParams(n=8, gain_step=0.5), engine="standalone")
net.estimate(0.6, 0.9)  # the single-estimate build, in the foreground
net.run_batch([0.5, 0.7, 0.9] * 10, [0.7, 0.9, 1.2] * 10)  # chunks of 16: in the background
assert build._PREFETCHING, "no background build started"
print("exiting", flush=True)  # as a reproduce worker does, its background build half made
"""


@pytest.mark.slow
def test_a_background_build_outlives_the_process_that_started_it(tmp_path, monkeypatch):
    """A process that ends first (a ``reproduce`` worker) leaves its background build to
    finish and install itself, so that the next run has it; before, the build died with
    the process every time, half made, and the next run started it again."""
    import subprocess
    import sys
    import time

    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "1")
    # Every object compiled: with the single estimate's objects shared, the chunks' build
    # can be done before the process exits, and the test would not see it under way.
    monkeypatch.setenv("CX_BODYSIZE_OBJECT_CACHE", "0")
    root = compiled.cache_dir()
    proc = subprocess.run(
        [sys.executable, "-c", _ENDS_EARLY], capture_output=True, text=True, timeout=600
    )
    ended = time.time()
    assert proc.returncode == 0 and "exiting" in proc.stdout, proc.stderr[-2000:]
    assert list(root.glob("*.build-*")), "the chunks' build was not under way at the exit"
    sizes: list[int] = []
    deadline = ended + 600
    while time.time() < deadline:
        sizes = _batch_sizes()
        if sizes == [1, 16] and not list(root.glob("*.build-*")):
            break
        time.sleep(1)
    assert sizes == [1, 16], f"the chunks' build did not finish after its process ended: {sizes}"
    (chunks,) = [
        b
        for b in compiled._builds(root)
        if compiled._read_manifest(b / "manifest.json")["spec"]["batch"] == 16
    ]
    assert compiled._read_manifest(chunks / "manifest.json")["built_at"] > ended
    assert build._usable(chunks) is not None  # complete: every file its manifest records
    assert not list(root.glob("*.build-*")), "a half-made build folder is left"
