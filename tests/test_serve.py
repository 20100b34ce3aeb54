"""The compiled network kept loaded, in the process (cx_bodysize.engine.inprocess) and in a
fork server (cx_bodysize.engine.serve): the same spikes as a one-off run of the binary, and
the next way down whenever one is not possible.

A small PB network with its decision neuron (N = 8) is built into a private cache.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cx_bodysize.engine import compiled, inprocess, scheduler, select, serve
from cx_bodysize.output import DecisionNeuron
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

pytestmark = pytest.mark.skipif(not select.compiler_available(), reason="no C++ compiler or make")

SMALL = ParallaxParams(n=8, gain_step=0.5)
GRID = [
    (math.radians(a), math.radians(b)) for a in (25, 40, 60, 80) for b in (a + 2, a + 9, a + 30)
]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path_factory.mktemp("serve_cache")))
    mp.setenv("CX_BODYSIZE_IN_PROCESS", "0")  # the servers; the in-process tests turn it on
    mp.setattr(compiled.CompiledRunner, "_loaded", {})
    yield compiled.cache_dir()
    compiled.CompiledRunner.close_all()
    mp.undo()


def _net(stop_early=True):
    return ParallaxNetwork(
        SMALL, engine="standalone", readout=DecisionNeuron(), stop_early=stop_early
    )


def _spikes(est):
    return [
        np.asarray(x)
        for x in (
            *est.layer1_spikes,
            *est.layer2_spikes,
            est.winner if est.winner is not None else -1,
        )
    ]


def _same(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _runs(net, monkeypatch, serving: bool, v_th=0.0):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1" if serving else "0")
    out = []
    for a, b in GRID:
        est = net.estimate(a, b, v_th=v_th)
        out.append(_spikes(est) + [est.readout])
    return out


@pytest.mark.parametrize("stop_early", [True, False])
def test_served_runs_give_the_spikes_of_one_off_runs(cache, monkeypatch, stop_early):
    net = _net(stop_early)
    for v_th in (0.0, 2.0):
        served = _runs(net, monkeypatch, True, v_th)
        runner = net._network(1)
        assert runner.manifest["serves"] is True
        assert runner._pool is not None and runner._pool.started >= 1
        assert runner._pool.failed is None
        one_off = _runs(net, monkeypatch, False, v_th)
        for s, o in zip(served, one_off, strict=True):
            assert _same(s[:-1], o[:-1])
            assert s[-1].keys() == o[-1].keys()
            for key in s[-1]:
                x, y = np.asarray(s[-1][key]), np.asarray(o[-1][key])
                if x.dtype == object:
                    assert all(np.array_equal(p, q) for p, q in zip(x, y, strict=True)), key
                else:
                    assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), key


def test_served_batches_give_the_winners_of_one_off_batches(cache, monkeypatch):
    monkeypatch.setattr(scheduler, "BUILD_AFTER_ESTIMATES", 0)  # in chunks of 16, built now
    net = _net()
    a, b = np.array(GRID * 4).T  # 48 estimates: three chunks of 16, two at a time on threads
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    served = net.run_batch(a, b, v_th=1.0)
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "0")
    one_off = net.run_batch(a, b, v_th=1.0)
    assert np.array_equal(served.winner, one_off.winner)
    assert np.array_equal(served.readout["fired"], one_off.readout["fired"])
    pool = net._network(16)._pool
    assert pool.started >= 1
    # The servers outlive the threads that started them: the next batch is served too.
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    again = net.run_batch(a, b, v_th=1.0)
    assert np.array_equal(again.winner, one_off.winner)
    assert pool.failed is None


def test_a_dead_server_falls_back_to_one_off_runs(cache, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net = _net()
    a, b = GRID[5]
    first = _spikes(net.estimate(a, b, v_th=0.0))
    runner = net._network(1)
    pool = runner._pool
    assert runner.serving
    for server in pool._idle:
        server.proc.kill()
        server.proc.wait()
    again = _spikes(net.estimate(a, b, v_th=0.0))
    assert _same(first, again)
    assert pool.failed is not None and not runner.serving
    assert _same(first, _spikes(net.estimate(a, b, v_th=0.0)))  # and it stays one-off
    runner._pool = None  # a new pool for the other tests


def test_serving_off_starts_no_server(cache, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "0")
    net = _net()
    runner = net._network(1)
    runner._pool = None
    net.estimate(*GRID[0])
    assert runner._pool is None or runner._pool.started == 0
    assert not runner.serving


def test_a_build_without_the_serving_mode_runs_once_a_run(cache, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net = _net()
    runner = net._network(1)
    reference = _spikes(net.estimate(*GRID[3]))
    monkeypatch.setitem(runner.manifest, "serves", False)
    old, runner._pool = runner._pool, None
    assert _same(reference, _spikes(net.estimate(*GRID[3])))
    assert runner._pool is None
    runner._pool = old


def test_a_run_that_reports_an_error_is_a_failure_not_a_result(cache, monkeypatch, tmp_path):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net = _net()
    net.estimate(*GRID[0])
    runner = net._network(1)
    name = next(iter(runner.manifest["inputs"].values()))["arg"]
    seen = {}

    def results(folder, code):
        seen["code"], seen["said"] = code, Path(folder, serve.OUTPUT_FILE).read_text()
        return "read"

    out = runner._pool.run(lambda folder: [f"{name}={tmp_path / 'missing.dat'}"], results)
    assert out == "read"
    assert seen["code"] != 0 or seen["said"].strip(), "a missing input file went unreported"
    assert runner._pool.failed is None  # the server itself is fine
    # and the run path makes it a failure, not a result
    with pytest.raises(compiled._BrokenBuild, match="exit code"):
        runner._served_results(runner._pool._idle[0].path, 1)


def test_an_answer_to_another_request_is_a_failure_not_a_result(cache, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net = _net()
    reference = _spikes(net.estimate(*GRID[4]))
    runner = net._network(1)
    pool = runner._pool
    (server,) = pool._idle
    real = server.proc.stdout

    class Stale:  # the server's next answer carries the number of an earlier request
        def readline(self):
            answer = real.readline()
            number = int(answer.split()[1])
            return answer.replace(f" {number} ", f" {number - 1} ", 1)

        def close(self):
            real.close()

    server.proc.stdout = Stale()
    assert _same(reference, _spikes(net.estimate(*GRID[4])))  # a one-off run instead
    assert pool.failed is not None and "to request" in pool.failed
    assert server.proc.poll() is not None
    runner._pool = None  # a new pool for the other tests


def test_a_child_that_dies_mid_run_is_answered_by_its_server(cache, monkeypatch, tmp_path):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net = _net()
    net.estimate(*GRID[0])
    runner = net._network(1)
    pool = runner._pool
    name = next(iter(runner.manifest["inputs"].values()))["arg"]
    bad = tmp_path / "not_a_number.dat"
    bad.write_bytes(b"\x00")  # a size the binary refuses: Brian2 reports it and exits non-zero
    codes = []
    out = pool.run(lambda folder: [f"{name}={bad}"], lambda folder, code: codes.append(code))
    assert out is None or codes  # answered, by the child or its server, never left waiting
    assert codes and (codes[0] != 0 or (Path(pool._idle[0].path) / serve.OUTPUT_FILE).read_text())
    assert pool.failed is None
    assert _same(_spikes(net.estimate(*GRID[0])), _spikes(net.estimate(*GRID[0])))


def test_an_interrupted_request_drops_its_server(cache, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net = _net()
    net.estimate(*GRID[0])
    pool = net._network(1)._pool
    (server,) = pool._idle

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(server, "request", interrupted)
    with pytest.raises(KeyboardInterrupt):
        net.estimate(*GRID[1])
    assert server not in pool._idle and server.proc.poll() is not None
    monkeypatch.undo()
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    net.estimate(*GRID[1])  # a new server
    assert pool.started == 2 and pool.failed is None


def test_patch_main_refuses_an_unexpected_main(tmp_path):
    main = tmp_path / "main.cpp"
    main.write_text("int main(int argc, char **argv) { return 0; }\n")
    assert serve.patch_main(main) is False
    assert main.read_text() == "int main(int argc, char **argv) { return 0; }\n"


def test_only_the_most_recently_used_builds_keep_servers(cache, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "1")
    monkeypatch.setattr(compiled, "MAX_SERVED", 1)
    first, second = _net(), ParallaxNetwork(ParallaxParams(n=8, gain_step=0.4), engine="standalone")
    reference = _spikes(first.estimate(*GRID[2]))
    assert first._network(1)._pool is not None
    second.estimate(*GRID[2])
    assert first._network(1)._pool is None  # stopped serving: the other build is newer
    assert second._network(1)._pool is not None
    assert _same(reference, _spikes(first.estimate(*GRID[2])))  # serves again, the same
    assert second._network(1)._pool is None


# -- in the process ---------------------------------------------------------------------------
def _all_runs(net, monkeypatch, mode: str, v_th: float):
    # "in_process" is the default order: in the process, else a server, else one-off runs.
    monkeypatch.setenv("CX_BODYSIZE_IN_PROCESS", "1" if mode == "in_process" else "0")
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "0" if mode == "one_off" else "1")
    return [
        _spikes(est) + [est.readout] for est in (net.estimate(a, b, v_th=v_th) for a, b in GRID)
    ]


def _same_runs(x, y) -> bool:
    for s, o in zip(x, y, strict=True):
        if not _same(s[:-1], o[:-1]) or s[-1].keys() != o[-1].keys():
            return False
        for key in s[-1]:
            a, b = np.asarray(s[-1][key]), np.asarray(o[-1][key])
            if a.dtype == object:
                if not all(np.array_equal(p, q) for p, q in zip(a, b, strict=True)):
                    return False
            elif not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                return False
    return True


@pytest.mark.parametrize("stop_early", [True, False])
def test_in_process_runs_give_the_spikes_of_one_off_and_served_runs(cache, monkeypatch, stop_early):
    net = _net(stop_early)
    runner = net._network(1)
    for v_th in (0.0, 2.0):
        requests = sum(s.requests for s in runner._pool._idle) if runner._pool else 0
        inside = _all_runs(net, monkeypatch, "in_process", v_th)
        assert runner.manifest["library"] == "cx_lib.so"
        assert isinstance(runner._library, inprocess.Library)  # the runs were in the process
        assert requests == (sum(s.requests for s in runner._pool._idle) if runner._pool else 0)
        one_off = _all_runs(net, monkeypatch, "one_off", v_th)
        served = _all_runs(net, monkeypatch, "served", v_th)
        assert _same_runs(inside, one_off)
        assert _same_runs(served, one_off)
    # a decision neuron that fired stopped the run early in the process too
    fired = [r for r in inside if r[-1]["fired"][0]]
    assert fired and all(r[-1]["n_spikes"][0] == 1 for r in fired) == stop_early


def test_in_process_runs_from_two_threads_are_those_of_one(cache, monkeypatch):
    from concurrent.futures import ThreadPoolExecutor

    net = _net()
    reference = _all_runs(net, monkeypatch, "in_process", 1.0)
    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(lambda ab: net.estimate(*ab, v_th=1.0), GRID * 3))
    for k, est in enumerate(results):
        assert _same(_spikes(est), reference[k % len(GRID)][:-1])


def test_a_library_that_cannot_be_loaded_falls_back_to_a_server(cache, monkeypatch):
    net = _net()
    reference = _all_runs(net, monkeypatch, "one_off", 0.0)
    runner = net._network(1)
    runner.close()  # no server started by an earlier test
    monkeypatch.setitem(runner.manifest, "library", "not_there.so")
    monkeypatch.setattr(runner, "_library", None)
    served = _all_runs(net, monkeypatch, "in_process", 0.0)  # asked for, not possible
    assert runner._library is False and runner._pool is not None and runner._pool.started >= 1
    assert _same_runs(served, reference)


def test_a_failing_in_process_run_falls_back_to_a_server(cache, monkeypatch):
    net = _net()
    reference = _all_runs(net, monkeypatch, "one_off", 2.0)
    inside = _all_runs(net, monkeypatch, "in_process", 2.0)
    runner = net._network(1)
    library = runner._library
    assert isinstance(library, inprocess.Library)

    def broken(values):
        raise OSError("the run did not end")

    runner.close()  # no server started by an earlier test
    monkeypatch.setattr(library, "run", broken)
    monkeypatch.setattr(runner, "_library", library)  # put back when the test ends
    after = _all_runs(net, monkeypatch, "in_process", 2.0)
    assert runner._library is False  # and it stays off for this build
    assert runner._pool is not None and runner._pool.started >= 1
    assert _same_runs(inside, reference) and _same_runs(after, reference)


def test_in_process_off_runs_in_a_server(cache, monkeypatch):
    net = _net()
    runner = net._network(1)
    runner._library = None
    _all_runs(net, monkeypatch, "served", 0.0)
    assert runner._library is None and runner._pool is not None and runner._pool.started >= 1


def test_a_build_whose_state_is_not_known_gets_no_library(tmp_path):
    assert inprocess._state("extern float *_array_g_v;\nextern const int _num__array_g_v;\n")
    assert inprocess._state("extern SomethingNew thing;\n") is None  # unknown: no snapshot
    assert inprocess._state("extern float *_array_g_v;\n") is None  # an array without a size
    for name, text in {
        "objects.h": "extern float *_array_g_v;\nextern const int _num__array_g_v;\n",
        "objects.cpp": "namespace brian {\n}\n",
        "main.cpp": "int main(int argc, char **argv) { return 0; }\n",
    }.items():
        (tmp_path / name).write_text(text)
    assert inprocess.write_source(tmp_path, ["_array_g_v"], []) is False
    assert not (tmp_path / inprocess.SOURCE).exists()
    assert (tmp_path / "objects.cpp").read_text() == "namespace brian {\n}\n"


def test_a_library_that_cannot_read_its_static_arrays_fails_its_set_up(
    cache, monkeypatch, tmp_path
):
    net = _net()
    _all_runs(net, monkeypatch, "in_process", 0.0)
    runner = net._network(1)
    specs = runner.manifest["inputs"]
    copy = tmp_path / "lib" / "cx_lib.so"  # another file: another state than the runner's
    copy.parent.mkdir()
    copy.write_bytes((runner.path / runner.manifest["library"]).read_bytes())
    with pytest.raises(OSError, match="set-up failed"):
        inprocess.Library.load(
            copy,
            tmp_path,  # a folder without the build's static arrays
            [(specs[n]["dtype"], specs[n]["size"]) for n in runner.manifest["library_inputs"]],
            [],
        )


def test_a_library_is_set_up_once_per_process(cache, monkeypatch):
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})  # not a runner of a test before
    net = _net()
    reference = _all_runs(net, monkeypatch, "in_process", 0.0)
    runner = net._network(1)
    first = runner._library
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})  # a second runner of the build
    again = _net()
    assert _same_runs(_all_runs(again, monkeypatch, "in_process", 0.0), reference)
    assert again._network(1)._library is first
    assert _same_runs(_all_runs(net, monkeypatch, "in_process", 0.0), reference)


def test_a_library_rebuilt_in_place_is_loaded_anew(cache, monkeypatch, tmp_path):
    """A build rebuilt in the same folder (here: a damaged one) has a new library file under
    the old name. The dynamic loader would give back the library already loaded under that
    name, set up and with the old build's state; each file is loaded by a name of its own."""
    net = _net()
    reference = _all_runs(net, monkeypatch, "in_process", 1.0)
    runner = net._network(1)
    old = runner._library
    assert isinstance(old, inprocess.Library)
    copy = tmp_path / "cx_lib.so"  # the same library, as another file at another path
    copy.write_bytes((runner.path / runner.manifest["library"]).read_bytes())
    names = {inprocess._unique_name(runner.path / "cx_lib.so"), inprocess._unique_name(copy)}
    assert len(names) == 2 and all(n.resolve().is_file() for n in names)
    compiled.CompiledRunner.close_all()
    next((runner.path / "static_arrays").iterdir()).unlink()  # damaged: rebuilt at its next run
    before = compiled.builds_made()
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})
    again = _net()
    assert _same_runs(_all_runs(again, monkeypatch, "in_process", 1.0), reference)
    assert compiled.builds_made() == before + 1
    assert again._network(1).path == runner.path and again._network(1)._library is not old


def test_a_forked_process_names_its_libraries_in_a_folder_of_its_own(tmp_path, monkeypatch):
    lib = tmp_path / "cx_lib.so"
    lib.write_bytes(b"not loaded here")
    mine = inprocess._unique_name(lib)
    monkeypatch.setattr(inprocess.os, "getpid", lambda: -12345)  # as a forked child sees it
    theirs = inprocess._unique_name(lib)
    assert theirs.parent != mine.parent and theirs.name == mine.name
    assert theirs.resolve() == lib.resolve() == mine.resolve()
    inprocess._remove_links(-12345)  # its exit removes only its own folder
    assert not theirs.parent.exists() and mine.parent.is_dir()


def test_chunks_run_in_the_process_on_copies_of_their_library(cache, monkeypatch):
    """A batch's chunks run in the process (the build's library, no server, no files), and
    a second chunk at once runs on a copy of the library loaded from a file of its own:
    another state, so that two runs at once are each those of a run alone."""
    monkeypatch.setattr(scheduler, "BUILD_AFTER_ESTIMATES", 0)  # in chunks of 16, built now
    net = _net()
    a = np.radians(np.linspace(25, 80, 48))  # 48 estimates, each another: three chunks of 16
    b = a + np.radians(np.linspace(2, 30, 48))
    monkeypatch.setenv("CX_BODYSIZE_SERVE", "0")
    one_off = net.run_batch(a, b, v_th=1.0)
    monkeypatch.setenv("CX_BODYSIZE_IN_PROCESS", "1")
    runner = net._network(16)
    seen = []
    run_in_process = runner._run_in_process

    def recorded(library, arrays):
        seen.append(arrays)
        return run_in_process(library, arrays)

    monkeypatch.setattr(runner, "_run_in_process", recorded)
    started = runner._pool.started if runner._pool else 0
    inside = net.run_batch(a, b, v_th=1.0)
    assert len(seen) >= 2  # the estimates in the network's range, in chunks of 16
    assert started == (runner._pool.started if runner._pool else 0)  # no server
    assert np.array_equal(inside.winner, one_off.winner)
    assert np.array_equal(inside.readout["fired"], one_off.readout["fired"])
    first = runner._library
    assert isinstance(first, inprocess.Library)
    with first._lock:  # busy, as in another thread's run: a copy is loaded
        spare = runner._idle_copy(first)
    assert spare is not first and spare in runner._spares
    assert spare.path.resolve().stat().st_ino != first.path.resolve().stat().st_ino
    with first._lock:
        assert runner._idle_copy(first) is spare  # idle: no third copy
    alone = [run_in_process(first, arrays) for arrays in seen[:2]]
    from concurrent.futures import ThreadPoolExecutor

    for _ in range(5):  # both copies at once, each with other inputs
        with ThreadPoolExecutor(2) as pool:
            both = list(pool.map(run_in_process, (first, spare), seen[:2]))
        for got, want in zip(both, alone, strict=True):
            assert got.keys() == want.keys()
            for key in got:
                assert all(np.array_equal(x, y) for x, y in zip(got[key], want[key], strict=True))
