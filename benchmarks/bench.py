"""Performance figures of cx_bodysize, machine-readable.

    python benchmarks/bench.py --json bench.json [--quick]

Every figure is measured in this run next to Brian2's plain runtime loop (the numpy
target, one ``restore()`` + ``run()`` per estimate), under ``baseline_<name>``, with the
ratio ``speedup_<name>``. These machines are noisy: compare ratios from one run, not
absolute times across runs. Nothing here asserts a target; the targets are in
``docs/performance.md``.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np


def _grid(n: int, seed: int = 0):
    from cx_bodysize.sweep import SweepConfig, accuracy_grid

    return accuracy_grid(SweepConfig(n=n), seed=seed)


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def bench_single(engine: str, repeats: int) -> dict:
    """Median wall time of one warm estimate."""
    from cx_bodysize.pb import ParallaxNetwork

    alphas, betas, _ = _grid(repeats + 1)
    net = ParallaxNetwork(engine=engine)
    t0 = time.perf_counter()
    net.estimate(alphas[0], betas[0])  # build (and compile, if not cached)
    first = time.perf_counter() - t0
    it = iter(range(1, repeats + 1))

    def one():
        i = next(it)
        net.estimate(alphas[i], betas[i])

    return {"median_ms": _median_ms(one, repeats), "first_s": first}


def bench_batch(engine: str, sizes: list[int]) -> dict:
    """Throughput of estimate_batch (decisions per second), warm, per batch size."""
    from cx_bodysize.pb import ParallaxNetwork

    out = {}
    for size in sizes:
        alphas, betas, k = _grid(size)
        net = ParallaxNetwork(engine=engine, max_chunk=max(size, 1))
        net.estimate_batch(alphas[:size], betas[:size])  # build
        t0 = time.perf_counter()
        r = net.run_batch(alphas, betas)
        wall = time.perf_counter() - t0
        out[str(size)] = {
            "decisions_per_s": size / wall,
            "wall_s": wall,
            "accuracy": float(np.mean(np.abs(r.k - k) <= 0.1)),
        }
    return out


def bench_clamp(repeats: int) -> dict:
    from cx_bodysize.neurons import class_2, current_clamp, published_protocol

    ramp = published_protocol(class_2)
    return {"median_ms": _median_ms(lambda: current_clamp(class_2, ramp, 300.0, 0.25), repeats)}


def bench_attempt_catch(repeats: int) -> dict | None:
    """Wall time of one robot catch attempt, if robot_bridge provides a benchmark hook."""
    try:
        from robot_bridge import scene as rb_scene
    except Exception:
        return None
    hook = getattr(rb_scene, "bench_attempt_catch", None)
    return None if hook is None else hook(repeats)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, required=True, help="where to write the figures")
    ap.add_argument("--quick", action="store_true", help="small sizes, about a minute")
    args = ap.parse_args(argv)

    from cx_bodysize.engine import resolve_engine

    fast = resolve_engine("auto")
    repeats = 10 if args.quick else 40
    sizes = [1, 10, 100, 1000] if args.quick else [1, 10, 100, 1000, 10000]
    fig: dict = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()},
        "engine": fast,
        "quick": args.quick,
    }
    t0 = time.perf_counter()
    single = bench_single(fast, repeats)
    base_single = bench_single("numpy", repeats)
    fig["single_decision_ms"] = single["median_ms"]
    fig["baseline_single_decision_ms"] = base_single["median_ms"]
    fig["speedup_single_decision"] = base_single["median_ms"] / single["median_ms"]
    fig["first_build_s"] = single["first_s"]

    batch = bench_batch(fast, sizes)
    fig["batch"] = batch
    best = max(batch.values(), key=lambda r: r["decisions_per_s"])
    fig["batch_decisions_per_s"] = best["decisions_per_s"]
    # Baseline: the plain loop, one run per estimate, in decisions per second.
    fig["baseline_batch_decisions_per_s"] = 1e3 / base_single["median_ms"]
    fig["speedup_batch_decisions"] = best["decisions_per_s"] / fig["baseline_batch_decisions_per_s"]
    fig["batch_numpy"] = bench_batch("numpy", [sizes[-2]])

    fig["current_clamp_ms"] = bench_clamp(5)["median_ms"]
    catch = bench_attempt_catch(5 if args.quick else 20)
    if catch is not None:
        fig["attempt_catch_ms"] = catch
    fig["peak_memory_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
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
