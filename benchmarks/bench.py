"""Performance figures of cx_bodysize, machine-readable.

    python benchmarks/bench.py --json bench.json [--quick]

Each figure ``<name>`` comes with Brian2's plain runtime baseline measured in the same run,
``baseline_<name>`` (the numpy target, one ``restore()`` + ``run()`` per estimate, Brian2's
own ``Network.run`` untouched), and the ratio ``speedup_<name>`` (baseline / ours, so above
1 is faster). These machines are noisy: compare ratios from one run, not absolute times
across runs. Nothing here asserts a target; the targets are in docs/performance.md.

Figures: ``single_decision_ms`` (median, warm: PB network plus decision neuron, 100 ms of
network time), ``single_estimate_ms`` (PB alone, 50 ms), ``batch_decisions_per_s`` (best
over the batch sizes, with ``batch`` per size and its decode accuracy),
``catch_experiment_s`` (10 balls, with the tool), ``gap_experiment_s`` (defaults; full
mode only), ``first_build_s`` (building the networks in a fresh process with Brian2's
compiled-code cache warm), ``peak_memory_mb`` (of the largest batch, in a fresh process),
``attempt_catch_ms`` (one robot catch attempt).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _grid(n: int, seed: int = 0):
    from cx_bodysize.sweep import SweepConfig, accuracy_grid

    return accuracy_grid(SweepConfig(n=n), seed=seed)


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


def bench_single(engine: str, repeats: int) -> dict:
    """Median wall time of one warm PB estimate and of one warm decision."""
    from cx_bodysize.model import BodySizeModel
    from cx_bodysize.pb import ParallaxNetwork

    alphas, betas, _ = _grid(repeats + 1)
    net = ParallaxNetwork(engine=engine)
    net.estimate(alphas[0], betas[0])
    model = BodySizeModel(seed=0, engine=engine)
    model.decide(alphas[0], betas[0], explore=False)
    return {
        "estimate_ms": _median_ms(lambda i: net.estimate(alphas[i + 1], betas[i + 1]), repeats),
        "decision_ms": _median_ms(
            lambda i: model.decide(alphas[i + 1], betas[i + 1], explore=False), repeats
        ),
    }


def bench_batch(engine: str, sizes: list[int], max_chunk: int = 5000) -> dict:
    """Throughput of decisions (PB + decision neuron) per batch size, warm."""
    from cx_bodysize.model import BodySizeModel

    out = {}
    model = BodySizeModel(seed=0, engine=engine)
    for size in sizes:
        alphas, betas, k = _grid(size)
        model.network.max_chunk = max_chunk
        model.fires_batch(alphas[: min(size, 8)], betas[: min(size, 8)])
        t0 = time.perf_counter()
        r = model.network.run_batch(alphas, betas, v_th=1.0)
        wall = time.perf_counter() - t0
        out[str(size)] = {
            "decisions_per_s": size / wall,
            "wall_s": wall,
            "accuracy": float(np.mean(np.abs(r.k - k) <= 0.1)),
        }
    return out


def bench_catch(engine: str | None) -> float:
    from robot_bridge.experiments.catch import CatchConfig, run_catch

    t0 = time.perf_counter()
    run_catch(CatchConfig(tool_length_m=0.12), 0, engine=engine, figures=False)
    return time.perf_counter() - t0


def bench_gap(engine: str | None) -> float:
    from cx_bodysize.fly.experiment import GapConfig, run_gap

    t0 = time.perf_counter()
    run_gap(GapConfig(), 0, engine=engine, figures=False)
    return time.perf_counter() - t0


_FRESH = """
import json, resource, sys, time
t0 = time.perf_counter()
from cx_bodysize.model import BodySizeModel
m = BodySizeModel(seed=0, engine=sys.argv[1])
m.decide(0.7, 0.9, explore=False)
build = time.perf_counter() - t0
size = int(sys.argv[2])
if size:
    import numpy as np
    from cx_bodysize.sweep import SweepConfig, accuracy_grid
    a, b, _ = accuracy_grid(SweepConfig(n=size), seed=0)
    m.network.max_chunk = int(sys.argv[3])
    m.network.run_batch(a, b, v_th=1.0)
print(json.dumps({"build_s": build,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def fresh_process(engine: str, size: int = 0, max_chunk: int = 5000) -> dict:
    """Build (and optionally run a batch) in a new interpreter: first build, peak memory."""
    out = subprocess.run(
        [sys.executable, "-c", _FRESH, engine, str(size), str(max_chunk)],
        capture_output=True, text=True, check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_attempt_catch(repeats: int) -> dict | None:
    """Wall time of one robot catch attempt (robot_bridge's own benchmark hook)."""
    try:
        from robot_bridge import bench_attempt_catch as hook
    except Exception:  # pragma: no cover - robot_bridge missing
        return None
    return hook(repeats)


def _pair(fig: dict, name: str, ours: float, base: float, higher_is_better: bool = False):
    fig[name] = ours
    fig[f"baseline_{name}"] = base
    fig[f"speedup_{name}"] = (ours / base) if higher_is_better else (base / ours)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, required=True, help="where to write the figures")
    ap.add_argument("--quick", action="store_true", help="small sizes, about a minute")
    args = ap.parse_args(argv)

    from cx_bodysize.engine import resolve_engine

    fast = resolve_engine("auto")
    repeats = 10 if args.quick else 30
    sizes = [1, 10, 100, 1000] if args.quick else [1, 10, 100, 1000, 10000, 100000]
    fig: dict = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()},
        "engine": fast,
        "quick": args.quick,
    }
    t0 = time.perf_counter()
    single = bench_single(fast, repeats)
    with _plain():
        base = bench_single("numpy", repeats)
    _pair(fig, "single_decision_ms", single["decision_ms"], base["decision_ms"])
    _pair(fig, "single_estimate_ms", single["estimate_ms"], base["estimate_ms"])

    batch = bench_batch(fast, sizes)
    fig["batch"] = batch
    best = max(batch.values(), key=lambda r: r["decisions_per_s"])
    # The baseline does one decision per plain run, in a Python loop.
    _pair(fig, "batch_decisions_per_s", best["decisions_per_s"], 1e3 / base["decision_ms"],
          higher_is_better=True)
    fig["batch_numpy_1000"] = bench_batch("numpy", [1000])["1000"]

    ours_catch = bench_catch(fast)
    with _plain():
        base_catch = bench_catch("numpy")
    _pair(fig, "catch_experiment_s", ours_catch, base_catch)
    if not args.quick:
        ours_gap = bench_gap(fast)
        with _plain():
            base_gap = bench_gap("numpy")
        _pair(fig, "gap_experiment_s", ours_gap, base_gap)

    fresh = fresh_process(fast)
    fresh_numpy = fresh_process("numpy")
    _pair(fig, "first_build_s", fresh["build_s"], fresh_numpy["build_s"])
    largest = sizes[-1]
    mem = fresh_process(fast, largest)
    fig["peak_memory_mb"] = mem["peak_mb"]
    fig["peak_memory_batch"] = largest
    fig["peak_memory_mb_idle"] = fresh["peak_mb"]

    catch = bench_attempt_catch(5 if args.quick else 20)
    if catch is not None:
        fig["attempt_catch_ms"] = catch
    fig["bench_peak_memory_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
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
