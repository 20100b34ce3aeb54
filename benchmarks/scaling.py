"""How the cost of a decision grows with N and with the batch size.

    python benchmarks/scaling.py [--json FILE] [--plot FILE]

For N = 46, 90, 180 and 360 neurons per layer (the gain step scaled so that every N covers
k from 1 to about 5.5), it times warm runs of the PB network with its decision neuron:

- one decision (batch 1) on the standalone engine and on the runtime (Cython), the median
  of several runs;
- batches of 16, 256, 4096 and 16384 estimates on the standalone engine (wall time per
  estimate, chunks running two at a time).

The table and the plot in docs/performance.md ("Cost against N and batch size") come
from here: ``--json benchmarks/results/scaling.json`` writes the rows with the CPU, and
``python benchmarks/report.py`` renders them into the page. Builds for new N are made on
first use (about 15 s each).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

from cx_bodysize.accuracy import AccuracyConfig, accuracy_grid
from cx_bodysize.model import DEFAULT_PB_PARAMS
from cx_bodysize.output import DecisionNeuron
from cx_bodysize.pb import ParallaxNetwork

NS = (46, 90, 180, 360)
BATCHES = (1, 16, 256, 4096, 16384)


def params_for(n: int):
    step = 0.05 * 89 / (n - 1)
    return dataclasses.replace(DEFAULT_PB_PARAMS, n=n, gain_step=step)


def time_single(net: ParallaxNetwork, a, b, repeats: int = 15) -> float:
    net.estimate(a[0], b[0], v_th=2.0)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        net.estimate(a[i], b[i], v_th=2.0)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def time_batch(net: ParallaxNetwork, a, b, size: int) -> float:
    """Wall time per estimate (ms) of a warm batch of ``size``, its chunk sizes built: the
    scheduler builds a chunk size only once enough cases were asked for, in the background,
    and runs single cases meanwhile (`cx_bodysize.engine.scheduler`), so the warm-up waits
    for those builds before the clock starts."""
    from cx_bodysize import engine
    from cx_bodysize.pb import BUILDER

    net.run_batch(a[:size], b[:size], v_th=2.0)  # asks for the builds it needs
    for chunk in set(net._scheduler().plan(size)):
        if chunk > 1:
            while engine.building(BUILDER, net._spec(chunk), net.engine):
                time.sleep(0.5)
            engine.runner(BUILDER, net._spec(chunk), net.engine)  # built now if it failed
    net.run_batch(a[:size], b[:size], v_th=2.0)  # loads what was built
    t0 = time.perf_counter()
    net.run_batch(a[:size], b[:size], v_th=2.0)
    return (time.perf_counter() - t0) / size * 1e3


def main() -> None:
    from cx_bodysize.engine import scheduler

    # Build every chunk size a batch plans at once (not after a process's first many
    # estimates, as a user's session does): the table is of warm, built batches.
    scheduler.BUILD_AFTER_ESTIMATES = 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    ap.add_argument(
        "--replot", action="store_true", help="plot the rows of --json, measure nothing"
    )
    args = ap.parse_args()
    if args.replot:
        plot(json.loads(args.json.read_text())["rows"], args.plot)
        return
    a, b, _ = accuracy_grid(AccuracyConfig(n=max(BATCHES), k_hi=5.3), seed=0)
    rows = []
    for n in NS:
        p = params_for(n)
        sa = ParallaxNetwork(p, engine="standalone", readout=DecisionNeuron())
        rt = ParallaxNetwork(p, engine="runtime", readout=DecisionNeuron())
        row = {
            "n": n,
            "neurons": 2 * n + 1,
            "single_standalone_ms": time_single(sa, a, b),
            "single_runtime_ms": time_single(rt, a, b),
        }
        for size in BATCHES[1:]:
            row[f"batch_{size}_ms_per_estimate"] = time_batch(sa, a, b, size)
        rows.append(row)
        print(json.dumps(row))
    print(
        "| N | one decision, standalone (ms) | one decision, runtime (ms) | "
        + " | ".join(f"batch {s} (ms per estimate)" for s in BATCHES[1:])
        + " |"
    )
    print("| --- " * (3 + len(BATCHES) - 1) + "|")
    for r in rows:
        print(
            f"| {r['n']} | {r['single_standalone_ms']:.2f} | {r['single_runtime_ms']:.1f} | "
            + " | ".join(f"{r[f'batch_{s}_ms_per_estimate']:.3f}" for s in BATCHES[1:])
            + " |"
        )
    if args.json:
        import platform
        import sys

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from sweep import _cpu

        doc = {"machine": platform.platform(), "cpu": _cpu(), "rows": rows}
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    if args.plot:
        plot(rows, args.plot)


def plot(rows: list[dict], path: Path) -> None:
    """Cost against N (left) and against the batch size (right)."""
    from matplotlib.figure import Figure

    from cx_bodysize.plotting import save_figure

    fig = Figure(figsize=(10, 4.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ns = [r["n"] for r in rows]
    ax1.plot(
        ns, [r["single_runtime_ms"] for r in rows], "o-", label="one decision, runtime (Cython)"
    )
    ax1.plot(ns, [r["single_standalone_ms"] for r in rows], "o-", label="one decision, standalone")
    for size in BATCHES[1:]:
        ax1.plot(
            ns,
            [r[f"batch_{size}_ms_per_estimate"] for r in rows],
            "s--",
            label=f"per estimate, batch {size}",
        )
    ax1.set_xlabel("N (neurons per PB layer)")
    ax1.set_ylabel("wall time (ms)")
    ax1.set_yscale("log")
    ax1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    for r in rows:
        ax2.plot(
            BATCHES,
            [r["single_standalone_ms"]] + [r[f"batch_{s}_ms_per_estimate"] for s in BATCHES[1:]],
            "o-",
            label=f"N = {r['n']}",
        )
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("batch size (estimates)")
    ax2.set_ylabel("wall time per estimate (ms), standalone")
    ax2.legend(fontsize=7)
    save_figure(fig, path)


if __name__ == "__main__":
    main()
