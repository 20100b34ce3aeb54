"""Performance figures of cx_bodysize, machine-readable.

    python benchmarks/bench.py --json bench.json [--quick]

Each figure ``<name>`` comes with Brian2's plain runtime baseline measured in the same run,
``baseline_<name>``, and the ratio ``speedup_<name>`` (baseline / ours for times, ours /
baseline for rates, so above 1 is faster). The baseline is what a plain Brian2 script does:
the numpy target, one ``restore()`` + ``run()`` of the whole window per decision, Brian2's
own ``Network.run`` untouched (``cx_bodysize.engine.plain_brian2_runs``). These machines are
noisy: compare ratios from one run, not absolute times across runs. Nothing here asserts a
target; the targets are in docs/performance.md.

Figures
-------
``single_decision_ms``
    Median wall time of one warm ``BodySizeModel.decide`` (PB network + decision neuron),
    over cases of the accuracy grid, at a V_th where about half of them fire: in the
    process (``cx_bodysize.engine.inprocess``).
``single_decision_served_ms``
    The same in a fork server (``CX_BODYSIZE_IN_PROCESS=0``, as before the library), in the
    same run.
``single_decision_oneoff_ms``
    The same with the compiled network not kept loaded (``CX_BODYSIZE_IN_PROCESS=0`` and
    ``CX_BODYSIZE_SERVE=0``: one start of the binary per decision, as before the fork
    server), in the same run.
``single_estimate_ms``
    The same for one ``ParallaxNetwork.estimate`` (PB alone, 50 ms window).
``batch_decisions_per_s``
    The best throughput of ``run_batch`` over the batch sizes; ``batch`` has each size's
    throughput, wall time and decode accuracy (within 0.1 of Eq. 1). The baseline is the
    plain loop of single decisions.
``catch_experiment_s``
    ``run_catch`` with the tool, seed 0, 10 balls, no figures: the median of three runs
    in the benchmark's process after one untimed run (which loads the compiled network).
    In full mode its plain baseline's three runs alternate with them run by run
    (``bench_catch_against_plain``), so that both meet the machine at the same time; in
    quick mode, without the untimed run, it has no baseline.
``catch_experiment_python_steps_s``
    The same with the robot's physics stepped in Python (``CX_BODYSIZE_FAST_STEP=0``, as
    before the compiled stepper), in the same run.
``arena_experiment_s``
    ``run_arena`` with its defaults, seed 0, no figures, after one untimed run (which
    makes Brian2's Cython extensions where they are not yet); ``arena_experiment_new_code_s``
    with Brian2's code objects made again at every run (``CX_BODYSIZE_CODE_REUSE=0``, as
    before), in the same run (full mode only).
``gap_experiment_s``
    ``run_gap`` with its defaults, seed 0, no figures.
``reproduce_s``
    ``cx-bodysize reproduce`` in a new process, warm caches (after one run of it that makes
    every build it needs; full mode only: minutes).
``reproduce_one_worker_s``
    The same warm ``reproduce`` with ``--workers 1`` (its runs one after another in one
    process, as before ``--workers``); ``reproduce_workers`` is the number of workers that
    ``reproduce_s`` and the other runs of ``reproduce`` here had (the default: the cores).
``first_reproduce_s``
    ``cx-bodysize reproduce`` as on a new machine: a new process whose home folder is new
    and empty, so that both the compiled builds and Brian2's Cython extensions are made
    (full mode only). ``second_reproduce_s`` is the second run in that home folder, right
    after it (warm, with the builds the first run made). ``first_reproduce_ratio`` is the
    first run over the faster of ``reproduce_s`` and ``second_reproduce_s``;
    ``first_reproduce_no_warmup_s`` the same without reproduce's background warm-up
    (``CX_BODYSIZE_WARMUP=0``, as before it), in the same run.
``batch_floor_decisions_per_s``
    A minimal compiled loop of the same neurons and steps (``benchmarks/floor.c``, the
    compiler flags of the builds), one process per core, on the batch of the best
    ``batch_decisions_per_s``, the best of three runs; ``batch_fraction_of_floor`` is ours
    over it.
``batch_served_decisions_per_s``
    The same best batch with its chunks in fork servers (``CX_BODYSIZE_IN_PROCESS=0``, as
    before chunks ran in the process), in the same run.
``first_build_s``
    A new process with an empty build cache, up to its first decision;
    ``first_build_no_pch_s`` the same without the precompiled header
    (``CX_BODYSIZE_PCH=0``), in the same run.
``peak_memory_mb``
    Peak resident memory for the largest batch: a new Python process running it (its own
    peak, ``VmHWM``: ``ru_maxrss`` there would be the benchmark's own size), plus two
    compiled chunks at once (``binary_peak_mb`` each, measured under GNU time); the Python
    process's peak per batch size is in ``peak_memory_python``. Chunks run in the process
    now (``engine.inprocess``), so the Python peak already holds them and the sum counts
    them twice: an upper bound.
``bench_wall_s``
    The wall time of the whole benchmark.
``attempt_catch_ms``
    One robot catch attempt (no baseline: no network involved).
``engine_agreement``
    Winners and decisions of the fastest engine against the runtime's on the accuracy
    grid at V_th = 0, 2 and 4 mV.

``--quick`` runs the batch sizes up to 10,000 and skips the experiments' baselines and
``reproduce_s``: about a minute with a warm build cache. The full run takes about an hour.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

V_TH = 2.0  # mV: about half of the accuracy grid fires


def _grid(n: int, seed: int = 0):
    from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid

    return accuracy_grid(AccuracyConfig(n=n), seed=seed)


def _median_ms(fn, repeats: int) -> float:
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        fn(i)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def _plain():
    from cx_bodysize.engine import plain_brian2_runs

    return plain_brian2_runs()


def bench_single(engine: str, repeats: int, plain: bool = False) -> dict:
    """Median wall time of one warm PB estimate and of one warm decision."""
    from cx_bodysize.model import BodySizeModel
    from cx_bodysize.pb import ParallaxNetwork

    alphas, betas, _ = _grid(repeats + 1)
    net = ParallaxNetwork(engine=engine)
    net.estimate(alphas[0], betas[0])
    model = BodySizeModel(seed=0, engine=engine, stop_early=not plain)
    model.v_th = V_TH
    model.decide(alphas[0], betas[0], explore=False)
    return {
        "estimate_ms": _median_ms(lambda i: net.estimate(alphas[i + 1], betas[i + 1]), repeats),
        "decision_ms": _median_ms(
            lambda i: model.decide(alphas[i + 1], betas[i + 1], explore=False), repeats
        ),
    }


def bench_batch(engine: str, sizes: list[int]) -> dict:
    """Throughput of decisions (PB + decision neuron) per batch size, warm."""
    from cx_bodysize.engine.batching import SIZES
    from cx_bodysize.model import BodySizeModel

    out = {}
    model = BodySizeModel(seed=0, engine=engine)
    alphas, betas, k = _grid(max(sizes))
    if engine == "standalone":  # warm: every chunk size built (a new machine builds them
        for s in SIZES:  # only once a process asks for enough: batching.BUILD_AFTER_ESTIMATES)
            model.network._network(s)
    for size in sorted(sizes):
        model.fires_batch(alphas[:size], betas[:size])  # warm: loaded, servers started
        t0 = time.perf_counter()
        r = model.network.run_batch(alphas[:size], betas[:size], v_th=V_TH)
        wall = time.perf_counter() - t0
        out[str(size)] = {
            "decisions_per_s": size / wall,
            "wall_s": wall,
            "accuracy": float(np.mean(np.abs(r.k - k[:size]) <= 0.1)),
        }
    return out


def bench_agreement(engine: str, other: str = "runtime") -> dict:
    """Do two engines give the same winners and decisions? The accuracy grid at 3 V_th."""
    from cx_bodysize.model import DEFAULT_PB_PARAMS
    from cx_bodysize.output import DecisionNeuron
    from cx_bodysize.pb import ParallaxNetwork

    a, b, _ = _grid(240)
    v = np.repeat([0.0, 2.0, 4.0], a.size)
    runs = [
        ParallaxNetwork(DEFAULT_PB_PARAMS, engine=e, readout=DecisionNeuron()).run_batch(
            np.tile(a, 3), np.tile(b, 3), v_th=v
        )
        for e in (engine, other)
    ]
    w0, w1 = runs[0].winner, runs[1].winner
    return {
        "engines": [engine, other],
        "cases": int(w0.size),
        "k_agreement": float(np.mean(w0 == w1)),
        "k_within_one_neuron": float(np.mean(np.abs(w0 - w1) <= 1)),
        "decision_agreement": float(np.mean(runs[0].readout["fired"] == runs[1].readout["fired"])),
    }


def _catch_once(engine: str | None) -> float:
    from robot_bridge.experiments.catch import CatchConfig, run_catch

    t0 = time.perf_counter()
    run_catch(CatchConfig(tool_length_m=0.12), 0, engine=engine, figures=False)
    return time.perf_counter() - t0


def bench_catch(engine: str | None, runs: int = 3) -> float:
    """The median of ``runs`` catch experiments in this process (the first also loads the
    compiled network): one run alone swung the ratio to plain Brian2 between 4x and 8x."""
    return statistics.median(_catch_once(engine) for _ in range(runs))


def bench_catch_against_plain(engine: str | None, runs: int = 3) -> tuple[float, float]:
    """The medians of ``runs`` catch experiments with ``engine`` and of ``runs`` with plain
    Brian2 (numpy), alternated run by run in this process after one untimed run of ours
    (which loads the compiled network), so that both meet the machine as it is then.
    Measured apart, minutes from each other, the plain baseline moved far more between two
    runs of the benchmark on one machine than ours did."""
    _catch_once(engine)
    ours, plain = [], []
    for _ in range(runs):
        ours.append(_catch_once(engine))
        with _plain():
            plain.append(_catch_once("numpy"))
    return statistics.median(ours), statistics.median(plain)


def bench_arena(engine: str | None) -> float:
    from robot_bridge.experiments.arena import ArenaConfig, run_arena

    t0 = time.perf_counter()
    run_arena(ArenaConfig(), 0, engine=engine, figures=False)
    return time.perf_counter() - t0


@contextlib.contextmanager
def _env(**values):
    """Environment variables set within the block (the engines read them at each call)."""
    before = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def bench_first_reproduce(again: bool = False) -> tuple[float, float | None]:
    """``cx-bodysize reproduce`` as a new user runs it: a new, empty home folder (no build
    cache, no Brian2 Cython cache), warm Python and OS file caches. With ``again``, also
    the user's second run in that home folder (warm, with the builds the first one made);
    else None in its place."""
    with tempfile.TemporaryDirectory() as home:
        env = dict(os.environ, HOME=home)
        for name in ("CX_BODYSIZE_CACHE_DIR", "XDG_CACHE_HOME"):
            env.pop(name, None)
        first = _time_reproduce(env)
        return first, _time_reproduce(env) if again else None


#: The floor's compiler flags: those of the compiled builds.
FLOOR_FLAGS = ("-O3", "-ffast-math", "-fno-finite-math-only", "-march=native")


def build_floor(cc: str, exe: Path, flags: tuple[str, ...] = FLOOR_FLAGS) -> Path:
    """benchmarks/floor.c compiled with ``cc`` and ``flags`` into ``exe``."""
    src = Path(__file__).with_name("floor.c")
    subprocess.run([cc, *flags, str(src), "-o", str(exe), "-lm"], check=True)
    return exe


def bench_floor(batch: int) -> float | None:
    """Decisions a second of benchmarks/floor.c on ``batch`` estimates, a process per core,
    the best of three runs."""
    import shutil

    from cx_bodysize.model import DEFAULT_PB_PARAMS

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    p = DEFAULT_PB_PARAMS
    steps = int(round(p.window_ms / p.dt_ms))
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_floor(cc, Path(tmp) / "floor")
        share = -(-batch // cores)
        walls = []
        for _ in range(3):  # the best of three: the floor is what the machine can do
            t0 = time.perf_counter()
            procs = [
                subprocess.Popen(
                    [str(exe), str(share), str(p.n), str(steps)], stdout=subprocess.PIPE
                )
                for _ in range(cores)
            ]
            # each prints its seconds, its decision spikes and the estimates it simulated
            simulated = sum(int(proc.communicate()[0].split()[2]) for proc in procs)
            walls.append(time.perf_counter() - t0)
    return simulated / min(walls)


def bench_gap(engine: str | None) -> float:
    from cx_bodysize.fly.experiment import GapConfig, run_gap

    t0 = time.perf_counter()
    run_gap(GapConfig(), 0, engine=engine, figures=False)
    return time.perf_counter() - t0


def bench_reproduce(engine: str, plain: bool) -> float:
    """Wall time of ``cx-bodysize reproduce`` in a new process."""
    env = dict(os.environ, CX_BODYSIZE_ENGINE=engine)
    if plain:
        env["CX_BODYSIZE_PLAIN_RUNS"] = "1"
    return _time_reproduce(env)


def _reproduce_workers() -> int:
    """The workers of ``reproduce`` by default here (the cores, at most its runs)."""
    from cx_bodysize import experiment
    from cx_bodysize.cli import _cores

    runs = sum(len(e.reproduce_runs()) for e in experiment.experiments())
    return min(_cores(), runs)


def _time_reproduce(env: dict, *args: str) -> float:
    """Wall time of ``cx-bodysize reproduce ARGS`` in a new process with ``env``, into a
    temporary folder."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "cx_bodysize.cli", "reproduce", "--out", tmp, *args],
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        return time.perf_counter() - t0


_FRESH = """
import json, resource, sys, time
t0 = time.perf_counter()
def peak_mb():
    # VmHWM is this process's own peak: its memory map is new at exec. ru_maxrss is not
    # (Linux carries it over exec from the forking parent, here the benchmark's process).
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
from cx_bodysize.model import BodySizeModel
m = BodySizeModel(seed=0, engine=sys.argv[1])
m.decide(0.7, 0.9, explore=False)
build = time.perf_counter() - t0
size = int(sys.argv[2])
if size:
    import numpy as np
    from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
    a, b, _ = accuracy_grid(AccuracyConfig(n=size), seed=0)
    m.network.run_batch(a, b, v_th=1.0)
print(json.dumps({"build_s": build, "peak_mb": peak_mb()}))
"""


def fresh_process(engine: str, size: int = 0, cache_dir: str | None = None) -> dict:
    """Build (and optionally run a batch) in a new interpreter: first build, peak memory."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["CX_BODYSIZE_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", _FRESH, engine, str(size)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def binary_peak_mb() -> float | None:
    """Peak memory of the largest compiled chunk (`max(SIZES)` decisions), run once under GNU time.

    A child's own ``ru_maxrss`` cannot be used: it counts the parent's pages at the fork.
    None where ``/usr/bin/time`` is missing.
    """
    import shutil

    from cx_bodysize.engine.batching import SIZES
    from cx_bodysize.model import DEFAULT_PB_PARAMS
    from cx_bodysize.output import DecisionNeuron
    from cx_bodysize.pb import ParallaxNetwork

    gnu_time = shutil.which("time") or (
        "/usr/bin/time" if os.path.exists("/usr/bin/time") else None
    )
    if gnu_time is None:
        return None
    net = ParallaxNetwork(DEFAULT_PB_PARAMS, engine="standalone", readout=DecisionNeuron())
    project = net._network(max(SIZES))  # the compiled runner of the largest chunk
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            [
                gnu_time,
                "-f",
                "%M",
                str(project.path / project.manifest["binary"]),
                "--results_dir",
                tmp + os.sep,
            ],
            cwd=project.path,
            capture_output=True,
            text=True,
        )
    try:
        return int(out.stderr.strip().splitlines()[-1]) / 1024
    except (ValueError, IndexError):
        return None


def bench_attempt_catch(repeats: int) -> dict | None:
    """Wall time of one robot catch attempt (robot_bridge's own benchmark hook)."""
    try:
        from robot_bridge import bench_attempt_catch as hook
    except Exception:  # pragma: no cover - robot_bridge missing
        return None
    return hook(repeats)


def _pair(fig: dict, name: str, ours: float, base: float | None, higher_is_better: bool = False):
    fig[name] = ours
    fig[f"baseline_{name}"] = base
    if base is None:
        fig[f"speedup_{name}"] = None
    else:
        fig[f"speedup_{name}"] = (ours / base) if higher_is_better else (base / ours)


def _cpu() -> str:
    """The CPU's model and widest vector extension (``benchmarks/sweep.py``'s)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sweep import _cpu as cpu

    return cpu()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, required=True, help="where to write the figures")
    ap.add_argument(
        "--quick", action="store_true", help="batches up to 10,000, no experiment baselines"
    )
    args = ap.parse_args(argv)

    from cx_bodysize.engine import resolve_engine

    fast = resolve_engine("auto")
    repeats = 15 if args.quick else 30
    sizes = [1, 10, 100, 1000, 10000] if args.quick else [1, 10, 100, 1000, 10000, 100000]
    fig: dict = {
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "engine": fast,
        "cpu": _cpu(),
        "quick": args.quick,
    }
    t0 = time.perf_counter()
    single = bench_single(fast, repeats)
    with _env(CX_BODYSIZE_IN_PROCESS="0"):  # the fork server, then a binary start each
        fig["single_decision_served_ms"] = bench_single(fast, repeats)["decision_ms"]
        with _env(CX_BODYSIZE_SERVE="0"):
            fig["single_decision_oneoff_ms"] = bench_single(fast, repeats)["decision_ms"]
    with _plain():
        base = bench_single("numpy", min(repeats, 10), plain=True)
    _pair(fig, "single_decision_ms", single["decision_ms"], base["decision_ms"])
    _pair(fig, "single_estimate_ms", single["estimate_ms"], base["estimate_ms"])
    fig["single_decision_ms_runtime"] = bench_single("runtime", repeats)["decision_ms"]

    batch = bench_batch(fast, sizes)
    fig["batch"] = batch
    best = max(batch.values(), key=lambda r: r["decisions_per_s"])
    # The baseline does one decision per plain run, in a Python loop.
    _pair(
        fig,
        "batch_decisions_per_s",
        best["decisions_per_s"],
        1e3 / base["decision_ms"],
        higher_is_better=True,
    )
    best_batch = max(batch, key=lambda k: batch[k]["decisions_per_s"])
    with _env(CX_BODYSIZE_IN_PROCESS="0"):  # the chunks in fork servers, as before
        served = bench_batch(fast, [int(best_batch)])[best_batch]
    fig["batch_served_decisions_per_s"] = served["decisions_per_s"]
    floor = bench_floor(int(best_batch))
    fig["batch_floor_decisions_per_s"] = floor
    fig["batch_fraction_of_floor"] = None if not floor else best["decisions_per_s"] / floor
    fig["batch_runtime_1000"] = bench_batch("runtime", [1000])["1000"]
    fig["engine_agreement"] = bench_agreement(fast)

    if args.quick:
        _pair(fig, "catch_experiment_s", bench_catch(fast), None)
    else:
        _pair(fig, "catch_experiment_s", *bench_catch_against_plain(fast))
    with _env(CX_BODYSIZE_FAST_STEP="0"):
        fig["catch_experiment_python_steps_s"] = bench_catch(fast)
    _pair(fig, "gap_experiment_s", bench_gap(fast), None)
    if not args.quick:
        # One untimed run first: on a new machine it compiles Brian2's Cython extensions
        # of the EB and FB (a one-off per machine, which the first-run figures count).
        bench_arena(fast)
        fig["arena_experiment_s"] = bench_arena(fast)
        with _env(CX_BODYSIZE_CODE_REUSE="0"):
            fig["arena_experiment_new_code_s"] = bench_arena(fast)
        with _plain():
            fig["baseline_gap_experiment_s"] = bench_gap("numpy")
        fig["speedup_gap_experiment_s"] = fig["baseline_gap_experiment_s"] / fig["gap_experiment_s"]
        bench_reproduce(fast, plain=False)  # warm-up: every build of every experiment
        _pair(
            fig,
            "reproduce_s",
            bench_reproduce(fast, plain=False),
            bench_reproduce("numpy", plain=True),
        )
        fig["reproduce_workers"] = _reproduce_workers()
        fig["reproduce_one_worker_s"] = _time_reproduce(dict(os.environ), "--workers", "1")
        fig["first_reproduce_s"], fig["second_reproduce_s"] = bench_first_reproduce(again=True)
        # Over the faster warm run, so that one slow warm run cannot make the target look met.
        warm = min(fig["reproduce_s"], fig["second_reproduce_s"])
        fig["first_reproduce_ratio"] = fig["first_reproduce_s"] / warm
        with _env(CX_BODYSIZE_WARMUP="0"):
            fig["first_reproduce_no_warmup_s"] = bench_first_reproduce()[0]

    with tempfile.TemporaryDirectory() as empty:
        fresh = fresh_process(fast, cache_dir=empty)
    with tempfile.TemporaryDirectory() as empty, _env(CX_BODYSIZE_PCH="0"):
        fig["first_build_no_pch_s"] = fresh_process(fast, cache_dir=empty)["build_s"]
    fresh_numpy = fresh_process("numpy")
    _pair(fig, "first_build_s", fresh["build_s"], fresh_numpy["build_s"])
    # Peak memory: the Python process (a new one per batch size), plus, for the standalone
    # engine, two compiled chunks at once (an upper bound: their peaks need not coincide,
    # and a chunk run in the process is in the Python peak already).
    fig["peak_memory_python"] = {}
    for size in [s for s in sizes if s >= 1000]:
        fig["peak_memory_python"][str(size)] = fresh_process(fast, size)["peak_mb"]
    fig["binary_peak_mb"] = binary_peak_mb() if fast == "standalone" else 0.0
    largest = sizes[-1]
    fig["peak_memory_mb"] = fig["peak_memory_python"][str(largest)] + 2 * (
        fig["binary_peak_mb"] or 0.0
    )
    fig["peak_memory_batch"] = largest
    # The plain runtime is too slow for the largest batch; its memory is measured at 1000
    # (so no ratio is given).
    fig["baseline_peak_memory_mb"] = fresh_process("numpy", 1000)["peak_mb"]
    fig["baseline_peak_memory_batch"] = 1000
    fig["speedup_peak_memory_mb"] = None

    catch = bench_attempt_catch(5 if args.quick else 20)
    if catch is not None:
        fig["attempt_catch_ms"] = catch
    fig["bench_wall_s"] = time.perf_counter() - t0

    text = json.dumps(fig, indent=2)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_suffix(args.json.suffix + ".tmp")
    tmp.write_text(text + "\n")
    tmp.replace(args.json)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
