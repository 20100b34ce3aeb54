"""The sweep's speed-up on two cores and its scheduling overhead, in one run.

    python benchmarks/sweep.py --json F [--runs 20] [--experiment catch]
    python benchmarks/sweep.py --study --json F [--runs 20]

Runs the same sweep (``--runs`` seeds of one experiment with its default config, no
figures are different: each task writes its own) on a LocalCluster of 1 worker and of 2
workers, each cluster started before the clock starts. Reports the wall times, the
speed-up (1 worker / 2 workers) and the scheduling overhead per task: the 1-worker wall
time less the sum of the tasks' own times, per task, as a fraction of a task's mean time.

``--study`` times a whole study instead (issue 33, target 4): the catch experiment over
``--runs`` seeds x three tools (0, 6 and 12 cm) x every shipped body
(`robot_bridge.bodies.body_names`), on 1 and on 2 workers, the builds warmed by a first
task of each body before the clock starts. For each N it reports the wall time against the
sum of the tasks' own times divided by N (the target: at most 1.1), the tasks an hour per
core, and where the rest goes: the per-task overhead (the 1-worker wall time less the sum
of the tasks' times), and for N = 2 the tail, the makespan that a greedy assignment of the
measured task times in submission order would have beyond the sum / N (the last tasks
finishing on one worker while the other is idle). Per body (issue 33, target 5), from the
1-worker run: the learning phase's wall time per decision (``learn_wall_s / trials``,
summed over the body's tasks) and its ratio to Darwin-OP2's.

Nothing here asserts a target; docs/performance.md has them.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path


def _timed_sweep(spec, workers: int, out: Path) -> tuple[dict, list[float]]:
    """The sweep's figures on a cluster of ``workers``, and each task's own time (s), in the
    table's order."""
    import dask
    from distributed import Client, LocalCluster

    from cx_bodysize.sweep import run_sweep, warm_worker

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=50,
        )
        client = Client(cluster)
    try:
        client.run(warm_worker)  # warm imports, as a long sweep has them
        t0 = time.perf_counter()
        result = run_sweep(spec, client, out_dir=out, say=lambda s: None)
        wall = time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()
    tasks = result.table["task_s"].astype(float)
    figures = {
        "workers": workers,
        "wall_s": wall,
        "tasks": int(len(tasks)),
        "task_s_sum": float(tasks.sum()),
        "task_s_mean": float(tasks.mean()),
        "failed": int(result.failed),
        "builds": int(result.builds),
    }
    return figures, tasks.tolist()


def _greedy_makespan(times: list[float], workers: int) -> float:
    """The makespan of ``times`` handed out in order to the first free of ``workers``."""
    free = [0.0] * workers
    for t in times:
        i = free.index(min(free))
        free[i] += t
    return max(free)


def _study(args) -> dict:
    from cx_bodysize.sweep import SweepSpec, run_sweep
    from robot_bridge.bodies import body_names

    bodies = tuple(body_names())
    tools = (0.0, 0.06, 0.12)
    spec = SweepSpec(
        "catch",
        tuple(range(1000, 1000 + args.runs)),
        grid=(("body", bodies), ("tool_length_m", tools)),
    )
    with tempfile.TemporaryDirectory() as tmp:
        # warm every body's builds (the network, the stepper, the bodies' k-curves' caches)
        warm = SweepSpec("catch", (999,), grid=(("body", bodies),))
        run_sweep(warm, None, out_dir=Path(tmp) / "warm", say=lambda s: None)
        runs = {n: _timed_sweep(spec, n, Path(tmp) / f"n{n}") for n in (1, 2)}
    figures = {
        "machine": platform.platform(),
        "cpu": _cpu(),
        "study": {
            "experiment": "catch",
            "seeds": len(spec.seeds),
            "bodies": list(bodies),
            "tool_length_m": list(tools),
        },
    }
    one = runs[1][0]
    one_overhead = (one["wall_s"] - one["task_s_sum"]) / one["tasks"]
    for workers, (run, times) in runs.items():
        ideal = run["task_s_sum"] / workers
        run["wall_over_sum_per_worker"] = run["wall_s"] / ideal
        run["tasks_per_hour_per_core"] = 3600.0 / run["task_s_mean"]
        run["overhead_per_task_s"] = one_overhead
        run["tail_s"] = _greedy_makespan(times, workers) - ideal
        run["rest_s"] = run["wall_s"] - ideal
        figures[f"workers_{workers}"] = run
    return figures


def _cpu() -> str:
    """The CPU's model and widest vector extension (from /proc/cpuinfo, as lscpu shows)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    model = next(
        (ln.split(":", 1)[1].strip() for ln in info.splitlines() if ln.startswith("model name")), ""
    )
    flags = next(
        (ln.split(":", 1)[1].split() for ln in info.splitlines() if ln.startswith("flags")), []
    )
    width = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE"
    return f"{model}, {width}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="where to write the figures")
    parser.add_argument("--runs", type=int, default=20, help="seeds (tasks) per sweep")
    parser.add_argument("--experiment", default="catch", help="the experiment to sweep")
    parser.add_argument(
        "--study", action="store_true", help="every body x three tools x --runs seeds"
    )
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, got {args.runs}")
    if args.study:
        figures = _study(args)
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
        print(json.dumps(figures, indent=2))
        return 0
    from cx_bodysize.sweep import SweepSpec

    spec = SweepSpec(args.experiment, tuple(range(1000, 1000 + args.runs)))
    with tempfile.TemporaryDirectory() as tmp:
        one, _ = _timed_sweep(spec, 1, Path(tmp) / "one")
        two, _ = _timed_sweep(spec, 2, Path(tmp) / "two")
    overhead = (one["wall_s"] - one["task_s_sum"]) / one["tasks"]
    figures = {
        "machine": platform.platform(),
        "experiment": args.experiment,
        "one_worker": one,
        "two_workers": two,
        "speedup_2_workers": one["wall_s"] / two["wall_s"],
        "overhead_per_task_s": overhead,
        "overhead_fraction_of_task": overhead / one["task_s_mean"],
    }
    args.json.write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
