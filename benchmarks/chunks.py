"""Cost per estimate of one compiled chunk by its size, and that chunking changes nothing.

    python benchmarks/chunks.py [SIZE ...]      # default: 256 4096

For each size: the median wall time per estimate of one warm run of the decision network
(PB + decision neuron) of that many estimates, served where the size is served; and of one
estimate alone over the whole window, as a batch's chunks run on a new machine before their
size is built (`batching.BUILD_AFTER_ESTIMATES`), in the process. Then the
decisions of 8,192 estimates at random V_th, in chunks of the built sizes against chunks of
up to the largest size given: the same winners, decisions and first-spike times, or it says
which differ. The figures behind `batching.SIZES` (docs/performance.md, "Batches").
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

os.environ.setdefault("CX_BODYSIZE_PREFETCH", "0")


def main(argv: list[str]) -> int:
    from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
    from cx_bodysize.engine import batching, registry, scheduler
    from cx_bodysize.model import BodySizeModel

    sizes = [int(a) for a in argv] or [256, 4096]
    scheduler.BUILD_AFTER_ESTIMATES = 0  # every chunk size built (this measures the built ones)
    net = BodySizeModel(seed=0).network
    a, b, _ = accuracy_grid(AccuracyConfig(n=max(sizes)), seed=0)
    for size in sizes:
        runner = net._network(size)
        values = net._inputs(a[:size], b[:size], {"v_th": np.full(size, 2.0)}, size)
        runner.run(values)  # warm: built, and a server started where it serves
        times = []
        for _ in range(20 if size <= 256 else 3):
            t0 = time.perf_counter()
            runner.run(values)
            times.append(time.perf_counter() - t0)
        how = "served" if runner.serving else "one-off"
        print(f"chunk of {size}: {np.median(times) / size * 1e6:.1f} us an estimate ({how})")
    single = net._network(1)
    v_th = np.full(256, 2.0)

    def inputs(lo, hi, size):
        return net._inputs(a[lo:hi], b[lo:hi], {"v_th": v_th[lo:hi]}, size)

    alone = net._scheduler()
    alone.as_singles(single, inputs, 0, 16)  # warm: loaded in the process
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        alone.as_singles(single, inputs, 0, 256)
        times.append((time.perf_counter() - t0) / 256)
    print(f"one estimate alone (the whole window, in the process): {np.median(times) * 1e6:.1f} us")
    a, b, _ = accuracy_grid(AccuracyConfig(n=8192), seed=3)
    v = np.random.default_rng(0).uniform(0, 5, a.size)
    built = net.run_batch(a, b, v_th=v)
    plan = registry.plan_chunks
    registry.plan_chunks = lambda total: batching.plan_chunks(total, (1, 16, *sizes))
    try:
        other = net.run_batch(a, b, v_th=v)
    finally:
        registry.plan_chunks = plan
    same = {
        "winners": np.array_equal(built.winner, other.winner),
        "decisions": np.array_equal(built.readout["fired"], other.readout["fired"]),
        "first spikes": np.array_equal(
            built.readout["first_spike_ms"], other.readout["first_spike_ms"], equal_nan=True
        ),
    }
    print(f"8,192 estimates, chunks of {batching.SIZES} against up to {max(sizes)}: {same}")
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
